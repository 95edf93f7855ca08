import re

import pytest

import viewteach


@pytest.fixture(scope="session")
def push_demo():
    """The scripted demonstration from the push scene's own start (also the default goal)."""
    return viewteach.scripted_demo("push", threads=2)


def scene_file(tmp_path, name, edit):
    """A copy of a bundled scene with `edit(text) -> text` applied, written to tmp_path."""
    text = edit(viewteach.bundled_scene(name))
    p = tmp_path / f"{name}-edited.toml"
    p.write_text(text)
    return str(p)


def set_key(text, key, value):
    new, n = re.subn(rf"(?m)^{key}\s*=\s*[^#\n]*", f"{key} = {value} ", text, count=1)
    assert n == 1, key
    return new
