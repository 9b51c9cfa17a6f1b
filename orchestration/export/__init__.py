"""Running a system elsewhere: in other FMI masters and hosts, and as one container FMU."""
