"""Procedural human-object motion on the default body: the embedded corpus and the kinematic baseline."""
