"""The system description: its model, the SSP reader and writer, the model descriptions of its
FMUs, the built-in systems, the checks, parameters, units, replacements and block sets."""
