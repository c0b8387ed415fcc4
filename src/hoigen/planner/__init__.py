"""High-level planner (paper §4): LLM → spatial relations → scene map → execution plan → paths.

`relations` holds the program formats and their validation, `llm` the backends (offline, OpenAI-
compatible, replay) and `ask`, `goals` the offline planner's goal library.
"""
