"""The files ``timoshenko-cosim new ROLE NAME`` writes (fmus/new.py): ``string.Template`` texts,
``$identifier``, ``$package``, ``$role`` and the like filled in. Not a block: nothing here is
imported."""
