"""Code digests (`benchmark.core.code_digest`): what a run's code is, checked on a scratch source tree."""

from __future__ import annotations

import textwrap

import pytest

from benchmark.core.code_digest import code_digest, module_closure, set_source_root, target_module
from benchmark.core.config import REPO_ROOT


@pytest.fixture
def tree(tmp_path):
    files = {
        "methods/__init__.py": "",
        "methods/nets/__init__.py": "from methods.nets.train import fit\nfrom methods.nets import a, b\n",
        "methods/nets/train.py": "from methods.nets.common import helper\n\ndef fit():\n    return helper()\n",
        "methods/nets/common.py": "def helper():\n    return 1\n",
        "methods/nets/a.py": "def make():\n    from methods.nets import fit\n    return fit\n",
        "methods/nets/b.py": "def make():\n    return 2\n",
        "benchmark/__init__.py": "",
        "benchmark/network_run/train.py": "import benchmark.core.tracking\nfrom methods.nets import fit\n",
        "benchmark/core/tracking.py": "X = 1\n",
    }
    for rel, text in files.items():
        (tmp_path / rel).parent.mkdir(parents=True, exist_ok=True)
        (tmp_path / rel).write_text(text)
    set_source_root(tmp_path)
    yield tmp_path
    set_source_root(REPO_ROOT)


def _write(root, rel, text):
    (root / rel).write_text(textwrap.dedent(text))
    set_source_root(root)  # forget what was read


def test_closure_follows_names_to_their_modules_not_whole_packages(tree):
    closure = module_closure(["benchmark.network_run.train", "methods.nets.a"], exclude=["methods.nets.b"])
    assert set(closure) == {"benchmark.network_run.train", "methods", "methods.nets", "methods.nets.a",
                            "methods.nets.common", "methods.nets.train"}  # fmt: skip
    assert "benchmark.core.tracking" not in closure  # not result code
    assert "methods.nets.b" not in closure  # a sibling method, excluded
    assert target_module("methods.nets.fit") == "methods.nets.train"


def test_docstrings_comments_and_formatting_do_not_count_but_code_does(tree):
    before = code_digest(["benchmark.network_run.train"])
    _write(
        tree,
        "methods/nets/common.py",
        '''
        """A helper."""


        def helper():  # the one
            """Returns one."""
            return (1)
        ''',
    )
    assert code_digest(["benchmark.network_run.train"]) == before
    _write(tree, "methods/nets/common.py", "def helper():\n    return 2\n")
    assert code_digest(["benchmark.network_run.train"]) != before


def test_a_change_in_one_method_leaves_the_other_methods_digest(tree):
    a, b = code_digest(["methods.nets.a"], ["methods.nets.b"]), code_digest(["methods.nets.b"], ["methods.nets.a"])
    _write(tree, "methods/nets/a.py", "def make():\n    return 3\n")
    assert code_digest(["methods.nets.a"], ["methods.nets.b"]) != a
    assert code_digest(["methods.nets.b"], ["methods.nets.a"]) == b


def test_a_declared_result_version_stands_for_the_source(tree):
    _write(tree, "methods/nets/b.py", "RESULT_VERSION = 1\n\ndef make():\n    return 2\n")
    first = code_digest(["methods.nets.b"])
    _write(tree, "methods/nets/b.py", "RESULT_VERSION = 1\n\ndef make():\n    return 2 + 0\n")
    assert code_digest(["methods.nets.b"]) == first  # declared: the edit does not matter
    _write(tree, "methods/nets/b.py", "RESULT_VERSION = 2\n\ndef make():\n    return 2 + 0\n")
    assert code_digest(["methods.nets.b"]) != first


def test_the_real_network_code_leaves_sibling_methods_out():
    closure = module_closure(["benchmark.network_run.train", "methods.networks.svt"], exclude=["methods.networks.mvt"])
    assert "methods.networks.svt" in closure and "methods.networks.mvt" not in closure
    assert "methods.networks.training" in closure and "benchmark.core.tracking" not in closure
    assert not any(m.startswith("methods.postprocess") for m in closure)
