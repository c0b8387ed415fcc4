"""Files in and out: motion files, atomic writes, exports."""
