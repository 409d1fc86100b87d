"""Topic names have one owner, `schemas/topics.toml`: `mrlab.topic_names` is generated
from it, and no other source file spells a registered topic as a string literal."""

import re
from pathlib import Path

from mrlab import topic_names
from mrlab.schemas import registry
from mrlab.schemas.topic_names_gen import OUTPUT, constant_name, render

SRC = Path(topic_names.__file__).resolve().parent


def test_generated_module_is_current():
    assert OUTPUT.read_text() == render(), "run: python -m mrlab.schemas.topic_names_gen"


def test_every_registered_topic_has_a_constant():
    assert set(topic_names.ALL) == set(registry().topics)
    for topic in topic_names.ALL:
        assert getattr(topic_names, constant_name(topic)) == topic


def test_constant_names():
    assert constant_name("/master/human/actuators") == "MASTER_HUMAN_ACTUATORS"
    assert constant_name("/events") == "EVENTS"


def test_no_topic_literal_outside_the_generated_module():
    pattern = re.compile("|".join(rf"[\"']{re.escape(t)}[\"']" for t in topic_names.ALL))
    found = []
    for path in sorted(SRC.rglob("*.py")):
        rel = path.relative_to(SRC).as_posix()
        if rel == "topic_names.py":
            continue
        for lineno, line in enumerate(path.read_text().splitlines(), 1):
            if pattern.search(line):
                found.append(f"{rel}:{lineno}: {line.strip()}")
    assert not found, "import the name from mrlab.topic_names:\n" + "\n".join(found)
