"""The native FMUs: the model compiled from one C99 source, for FMI tools without Python (see :mod:`.build`)."""
