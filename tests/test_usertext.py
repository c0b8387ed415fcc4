"""hoigen.usertext: secrets redacted, user text inert on the console, long text capped."""

from __future__ import annotations

from rich.console import Console

from hoigen.usertext import MAX_ECHO_CHARS, add_secret, cap, for_console, plain, redact

KEY = "sk-unit-test-key-0123456789"


def test_environment_key_is_redacted(monkeypatch):
    monkeypatch.setenv("OPENAI_API_KEY", KEY)
    assert redact(f"key={KEY}; again {KEY}") == "key=***; again ***"


def test_short_values_are_not_treated_as_secrets(monkeypatch):
    monkeypatch.setenv("OPENAI_API_KEY", "x")
    assert redact("x marks the spot") == "x marks the spot"


def test_a_key_given_in_code_is_redacted_too(monkeypatch):
    monkeypatch.delenv("OPENAI_API_KEY", raising=False)
    add_secret("explicit-key-98765")
    assert redact("use explicit-key-98765 now") == "use *** now"


def test_control_codes_become_visible_placeholders():
    assert plain("a\x1b[31mred\x07\u202eb\nc") == "a\ufffd[31mred\ufffd\ufffdb c"


def test_markup_in_user_text_prints_literally():
    text = "[/b] and [red]x[/red] \\[i]"
    console = Console(record=True, width=200)
    console.print(f"[bold]{for_console(text)}[/]")
    assert console.export_text().strip() == text


def test_long_text_is_capped_with_a_count():
    text = "y" * (MAX_ECHO_CHARS + 50)
    assert cap(text) == "y" * MAX_ECHO_CHARS + "… (50 more characters)"
    assert plain(text, None) == text


def test_a_long_message_keeps_its_start_and_its_end():
    from hoigen.usertext import MAX_MESSAGE_CHARS, shorten_message

    message = "scene x: unknown category '" + "a" * 5000 + "'; run `hoigen catalog`."
    short = shorten_message(message)
    assert len(short) < MAX_MESSAGE_CHARS + 60
    assert short.startswith("scene x: unknown category 'aaa") and short.endswith("'; run `hoigen catalog`.")
