"""Planner backends: where relation programs come from (offline, openai:MODEL, replay:FILE)."""

from hoigen.planner.llm.base import (
    LLMBackend,
    PlannerRequest,
    ask,
    backend_meta,
    build_messages,
    make_backend,
)

__all__ = ["LLMBackend", "PlannerRequest", "ask", "backend_meta", "build_messages", "make_backend"]
