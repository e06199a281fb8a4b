"""The demo: the procedural ossicles phantom's map, models and the built-in demo frame."""
