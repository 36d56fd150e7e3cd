"""Every command line the documentation shows is accepted by the project's own parsers (no
invented option or value), the README's included, and the how-tos' code runs."""
from __future__ import annotations

import re
import shlex
from pathlib import Path

import numpy as np
import pytest

REPO = Path(__file__).resolve().parents[1]
DOCS = REPO / "docs"
#: Packages with a ``cli.build_parser()`` (``python -m reports`` builds its parser inside main).
PARSED = ("weatherfit", "training", "evaluation")


def _bash_commands(text: str) -> list[str]:
    out = []
    for block in re.findall(r"```bash\n(.*?)```", text, flags=re.S):
        for line in block.replace("\\\n", " ").splitlines():
            line = line.split("  #")[0].strip()
            if line and not line.startswith("#"):
                out.append(line)
    return out


def _documented() -> list[tuple[str, str]]:
    cmds = []
    for page in [REPO / "README.md", *sorted(DOCS.glob("*.md"))]:  # the README's quickstart too
        for line in _bash_commands(page.read_text()):
            words = shlex.split(line)
            if len(words) > 2 and words[:2] == ["python", "-m"] and words[2] in PARSED and "--help" not in words:
                cmds.append((page.name, line))
    return cmds


def _parser(package: str):
    if package == "weatherfit":
        from weatherfit.cli import build_parser
    elif package == "training":
        from training.cli import build_parser
    else:
        from evaluation.cli import build_parser
    return build_parser()


def test_the_docs_show_commands_of_every_package_and_the_how_tos():
    pages = {page for page, _ in _documented()}
    assert {"README.md", "index.md", "howto-ray.md", "howto-curriculum.md", "howto-building.md"} <= pages, pages


@pytest.mark.parametrize(("page", "line"), _documented(), ids=lambda v: v if v.endswith(".md") else None)
def test_a_documented_command_parses(page, line):
    words = shlex.split(line)
    try:
        _parser(words[2]).parse_args(words[3:])
    except SystemExit as e:  # argparse: an unknown option or a bad value exits 2
        pytest.fail(f"{page}: `{line}` is refused by python -m {words[2]} (exit {e.code})")


def test_the_curriculum_how_tos_sampler_is_a_working_curriculum():
    from reports.style import algo_label
    from training.learning.curricula import CURRICULA, LevelContext, LevelSampler, make_sampler

    block = re.findall(r"```python\n(.*?)```", (DOCS / "howto-curriculum.md").read_text(), flags=re.S)[0]
    namespace: dict = {}
    try:
        exec(block, namespace)  # noqa: S102 - the page's own example (it registers "hotside")
        assert type(make_sampler("hotside")) is namespace["HotSideSampler"] and algo_label("hotside") == "Hot side"
    finally:
        CURRICULA.pop("hotside", None)  # the other tests see the project's curricula only
    sampler = namespace["HotSideSampler"](seed=0)
    assert isinstance(sampler, LevelSampler)
    choices = sampler.next_levels(3, LevelContext(s0=np.zeros((3, 20)), phi_index=(0, 1, 2, 3, 4)))
    phis = np.array([c.phi for c in choices])
    assert phis.shape == (3, 5) and (phis >= 0.5).all() and (phis <= 1.0).all()
    assert [c.episode for c in choices] == [0, 1, 2] and sampler.round_updates(choices)
    # The state round trip the page promises: a restored sampler draws the same next levels.
    state = sampler.state_dict()
    twin = namespace["HotSideSampler"](seed=1)
    twin.load_state_dict(state)
    ctx = LevelContext(s0=np.zeros((1, 20)), phi_index=(0, 1, 2, 3, 4))
    np.testing.assert_array_equal(sampler.next_levels(1, ctx)[0].phi, twin.next_levels(1, ctx)[0].phi)


def _numpy_fields():
    import importlib.util

    spec = importlib.util.spec_from_file_location("numpy_fields", DOCS / "extensions" / "numpy_fields.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def test_the_reference_reads_prose_fields_as_descriptions_and_keeps_types():
    nf = _numpy_fields()
    doc = ("Summary.\n\nParameters\n----------\nseed : run seed (episode seeds derive from it).\n"
           "address : str, optional\n    Cluster to connect to.\nn, m : the grid's sizes,\n    in cells.\n\n"
           "Returns\n-------\nout : the table.\n")
    new = nf.rewrite_fields(doc).splitlines()
    assert new[new.index("seed") + 1] == "    run seed (episode seeds derive from it)."
    assert "address : str, optional" in new                 # a type stays a type
    assert new[new.index("n, m") + 1:new.index("n, m") + 3] == ["    the grid's sizes,", "    in cells."]
    assert "out : the table." in new                        # only field sections are rewritten
    assert nf.strip_roles("see :func:`train` and :class:`~x.Y`") == "see ``train`` and ``x.Y``"
    assert not nf.looks_like_type("the level sampler.") and nf.looks_like_type("sequence of int")
    assert nf.looks_like_type("bytes or binary file object")
