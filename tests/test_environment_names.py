"""``REPRO_*`` variables that repro does not read, and a lock folder it cannot use, are said, not
ignored silently (issue 34): a misspelt ``REPRO_CACHEDIR`` left the cache where it was."""

from __future__ import annotations

import os
import warnings

import pytest

from repro.base.environment import INTERNAL, VARIABLES, check_environment


@pytest.mark.parametrize("typo, meant", [("REPRO_CACHEDIR", "REPRO_CACHE_DIR"),
                                         ("REPRO_LOCK_TIMOUT", "REPRO_LOCK_TIMEOUT"),
                                         ("REPRO_CACHE_KEYS", "REPRO_CACHE_KEY")])
def test_a_misspelt_variable_is_named_with_the_one_meant(typo, meant):
    with pytest.warns(UserWarning, match=f"{typo} is not a variable repro reads.*did you mean {meant}"):
        check_environment({typo: "/somewhere"})


def test_known_and_internal_variables_pass_without_a_word():
    env = {name: var.default for name, var in VARIABLES.items()} | {name: "1" for name in INTERNAL}
    env["REPRO_LOCK_TIMEOUT"] = "60"
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        check_environment(env)


def test_a_lock_folder_open_to_others_is_not_replaced_silently(tmp_path, monkeypatch):
    from repro.framework.locks import user_lock_dir

    shared = tmp_path / "shared"
    shared.mkdir()
    os.chmod(shared, 0o777)
    monkeypatch.setenv("REPRO_LOCK_DIR", str(shared))
    monkeypatch.setenv("XDG_RUNTIME_DIR", str(tmp_path / "runtime"))
    with pytest.warns(UserWarning, match="REPRO_LOCK_DIR=.*cannot hold the locks.*writable by group or others"):
        used = user_lock_dir()
    assert used != shared and used == tmp_path / "runtime" / "repro"
