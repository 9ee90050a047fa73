"""The generated reference pages (docs/reference/*.md) match the code they are generated from."""
from __future__ import annotations

import importlib.util
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]


def _gen():
    spec = importlib.util.spec_from_file_location("gen_reference", ROOT / "tools" / "gen_reference.py")
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


def test_generated_reference_pages_are_current():
    gen = _gen()
    pages = gen.render()
    assert set(pages) == {"ros-parameters.md", "ros-topics.md", "config-keys.md", "cli.md"}
    bad = gen.stale(pages)
    assert not bad, (f"stale generated docs page(s) {', '.join('docs/reference/' + b for b in bad)}: "
                     f"regenerate with '.venv/bin/{gen.COMMAND}' and commit them")


def test_every_declared_ros_parameter_and_topic_is_in_the_reference():
    """Guards the generator itself: a parameter or topic it silently dropped would leave a current but
    incomplete page."""
    gen = _gen()
    pages = gen.render()
    for node in gen.NODE_SPEC_SOURCES:
        _, specs = gen.node_specs(node)
        assert specs, node
        for s in specs:
            assert f"| `{s.name}` |" in pages["ros-parameters.md"], (node, s.name)
    from cvt_msgs_py import topics
    for name in topics.TOPICS:
        assert f"| `{name}` |" in pages["ros-topics.md"], name
    from cvt_sim import params
    keys = getattr(params, "CONFIG_KEYS", None) or params._KEYS
    for section, table in keys.items():
        for key, (fld, _) in table.items():
            assert f"`{section}.{fld}`" in pages["config-keys.md"], (section, key)


def test_stale_page_is_detected(tmp_path, monkeypatch):
    gen = _gen()
    monkeypatch.setattr(gen, "REFERENCE", tmp_path)
    pages = {"cli.md": "current\n"}
    (tmp_path / "cli.md").write_text("old\n")
    assert gen.stale(pages) == ["cli.md"]
    (tmp_path / "cli.md").write_text("current\n")
    assert gen.stale(pages) == []
