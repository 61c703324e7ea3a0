"""Issue 33, item 6 (parts 1 and 3): an exported controller knows the tables its certificate is for.

The audit edited an exported ``.npz`` (policy zeroed, K += 5): the runtime loaded it without
complaint and its certificate still claimed P_f = 0.99999985.  Now the certificate carries the
SHA-256 of the tables (``certificate["tables"]["sha256"]``, in ``ctrl.json``, inside the
``.npz`` and in the C source); ``ctrl.py`` recomputes it on loading and refuses tables, or a
``ctrl.json``, that do not match, and the C ``ctrl_check_tables()`` recomputes it over the
compiled tables.  A plain digest is a checksum, not a signature: these tests are about
corruption and mix-ups (an edit that does not also rewrite the digest), not about an attacker.
"""

from __future__ import annotations

import hashlib
import json
import re
import shutil
import subprocess

import numpy as np
import pytest

import repro
from repro.export import runtime as RT
from test_export import c_compiler, load_module

MISMATCH = r"was issued for other tables: it gives their SHA-256 as [0-9a-f]{64}, the tables at hand hash to " \
           r"[0-9a-f]{64}\. The files are corrupted, edited, or mixed from two exports; export the controller again"


@pytest.fixture(scope="module")
def solutions():
    """The running example (sin, 3-D reduced to 1-D) and, as "another export", the counterexample game."""
    from repro.framework.testing import counterexample

    running = repro.Problem.from_experiment("running_example_psi", overrides=["tracking=none", "spec.horizon=8"])
    game, reduction, relation, abstraction, spec = counterexample(horizon=5)
    other = repro.Problem(game=game, spec=spec, abstraction=abstraction, reduction=reduction, relation=relation,
                          x0=np.zeros(1))
    return running.solve(), other.solve()


def npz_arrays(path) -> dict[str, np.ndarray]:
    with np.load(path, allow_pickle=False) as z:
        return {k: z[k] for k in z.files}


def documented_digest(arrays) -> str:
    """The encoding the runtime's docstring states, written out again with hashlib."""
    h = hashlib.sha256(b"repro.controller.tables/npz\0")
    for name in sorted(arrays):
        if name != "certificate":
            a = arrays[name]
            h.update(f"{name}\0{a.dtype.str}\0{','.join(map(str, a.shape))}\0{a.nbytes}\0".encode() + a.tobytes())
    return h.hexdigest()


# ----------------------------------------------------------------------------- npz + ctrl.py
def test_the_certificate_carries_the_sha256_of_every_table(solutions, tmp_path):
    running, _ = solutions
    export = running.export_controller(tmp_path / "ctrl", format="npz")
    arrays = npz_arrays(export.files["tables"])
    digest = documented_digest(arrays)
    record = export.certificate["tables"]
    assert record["sha256"] == digest and record["encoding"] == "repro.controller.tables/npz"
    assert "not authentication" in record["meaning"]
    assert json.loads(str(arrays["certificate"]))["tables"] == record
    assert json.loads(export.files["certificate"].read_text())["tables"] == record
    ctrl = load_module(export.files["module"]).ExportedController()
    assert ctrl.tables_sha256 == digest
    assert int(arrays["format_version"]) == RT.FORMAT_VERSION == 3
    # every array but the certificate is covered: the policy, the DFA, the scalars, the version
    assert {"policy", "tau", "K", "epsilon", "phicode", "format_version"} <= set(arrays) - {"certificate"}


def _policy_zeroed(a, other):
    assert a["policy"].any()
    a["policy"] = np.zeros_like(a["policy"])


def _k_plus_5(a, other):
    a["K"] = a["K"] + 5.0


def _slope_of_another_export(a, other):
    assert a["slope"].shape == other["slope"].shape and not np.array_equal(a["slope"], other["slope"])
    a["slope"] = other["slope"]


def _certificate_of_another_export(a, other):
    a["certificate"] = other["certificate"]


def _one_bit_of_epsilon(a, other):
    a["epsilon"] = np.asarray(np.nextafter(a["epsilon"], 1.0))


def _an_extra_array(a, other):
    a["note"] = np.arange(3)


def _policy_as_int32(a, other):
    a["policy"] = a["policy"].astype(np.int32)       # the same numbers, other bytes: not the certified file


EDITS = [_policy_zeroed, _k_plus_5, _slope_of_another_export, _certificate_of_another_export, _one_bit_of_epsilon,
         _an_extra_array, _policy_as_int32]


@pytest.mark.parametrize("edit", EDITS, ids=lambda f: f.__name__.strip("_"))
def test_an_edited_npz_is_refused_by_the_exported_runtime(solutions, tmp_path, edit):
    running, other = solutions
    export = running.export_controller(tmp_path / "ctrl", format="npz")
    theirs = npz_arrays(other.export_controller(tmp_path / "other" / "ctrl", format="npz").files["tables"])
    arrays = npz_arrays(export.files["tables"])
    edit(arrays, theirs)
    np.savez_compressed(export.files["tables"], **arrays)
    module = load_module(export.files["module"])
    with pytest.raises(module.TablesMismatchError, match=r"the certificate inside .*ctrl\.npz " + MISMATCH):
        module.ExportedController()
    assert issubclass(module.TablesMismatchError, ValueError)


def test_the_command_line_refuses_an_edited_npz(solutions, tmp_path):
    import sys

    running, _ = solutions
    export = running.export_controller(tmp_path / "ctrl", format="npz")
    arrays = npz_arrays(export.files["tables"])
    _k_plus_5(arrays, None)
    np.savez_compressed(export.files["tables"], **arrays)
    proc = subprocess.run([sys.executable, "-I", "-B", str(export.files["module"])], capture_output=True, text=True,
                          timeout=60)
    assert proc.returncode != 0 and "TablesMismatchError" in proc.stderr and "issued for other tables" in proc.stderr


def test_a_ctrl_json_that_does_not_match_the_tables_is_refused(solutions, tmp_path):
    running, other = solutions
    problem = running.problem
    export = running.export_controller(tmp_path / "ctrl", format="npz")
    module = load_module(export.files["module"])
    good = json.loads(export.files["certificate"].read_text())
    module.ExportedController()                                          # the .json beside: checked, fine
    module.ExportedController(certificate=export.files["certificate"])   # given explicitly: fine
    bad = tmp_path / "bad.json"

    # the digest of ctrl.json edited (one hex digit)
    cert = json.loads(json.dumps(good))
    d = cert["tables"]["sha256"]
    cert["tables"]["sha256"] = d[:-1] + ("0" if d[-1] != "0" else "1")
    bad.write_text(json.dumps(cert))
    with pytest.raises(module.TablesMismatchError, match=re.escape(str(bad)) + " " + MISMATCH):
        module.ExportedController(certificate=bad)
    export.files["certificate"].write_text(json.dumps(cert, indent=2))   # the same, as the .json beside
    with pytest.raises(module.TablesMismatchError, match=r"ctrl\.json " + MISMATCH):
        module.ExportedController()

    # ctrl.json of another export beside the tables
    theirs = other.export_controller(tmp_path / "other" / "ctrl", format="npz").files["certificate"]
    shutil.copy(theirs, export.files["certificate"])
    with pytest.raises(module.TablesMismatchError, match=r"ctrl\.json " + MISMATCH):
        module.ExportedController()

    # ctrl.json of the same tables certified at another x0: the digest matches, the certificate does not
    x0 = np.asarray(problem.x0, float) + np.array([0.1, 0.0, 0.0])
    moved = running.export_controller(tmp_path / "moved" / "ctrl", format="npz", x0=x0)
    assert moved.certificate["tables"]["sha256"] == good["tables"]["sha256"]
    assert moved.certificate["guarantee"] != good["guarantee"]
    shutil.copy(moved.files["certificate"], export.files["certificate"])
    with pytest.raises(module.TablesMismatchError,
                       match=r"ctrl\.json is not the certificate inside .*ctrl\.npz: they differ at \['guarantee'\]"):
        module.ExportedController()

    # a certificate without a digest
    cert = json.loads(json.dumps(good))
    del cert["tables"]
    bad.write_text(json.dumps(cert))
    with pytest.raises(module.TablesMismatchError, match=r"carries no digest of the tables"):
        module.ExportedController(certificate=bad)

    # without a .json beside, the tables are checked against the certificate inside the .npz alone
    export.files["certificate"].unlink()
    assert module.ExportedController().certificate == good


# ----------------------------------------------------------------------------- C
CHECK = r"""
#include <stdio.h>
#include <string.h>
#include "ctrl.h"

int main(void)
{
    char hex[65];
    int rc = ctrl_check_tables();
    ctrl_tables_sha256(hex);
    /* rc, the digest recomputed, the header's, and whether the certificate in the source carries the latter */
    printf("%d %s %s %d\n", rc, hex, CTRL_TABLES_SHA256, strstr(ctrl_certificate(), CTRL_TABLES_SHA256) != NULL);
    return 0;
}
"""


def run_check(cc: str, work, flags=("-std=c99", "-Wall", "-Wextra", "-pedantic", "-Werror", "-O2",
                                    "-ffp-contract=off")) -> tuple[int, str, str, bool]:
    """Compile ctrl.c with CHECK and run it: (ctrl_check_tables(), recomputed, CTRL_TABLES_SHA256, in the certificate)."""
    (work / "check.c").write_text(CHECK)
    proc = subprocess.run([cc, *flags, "ctrl.c", "check.c", "-o", "check", "-lm"], cwd=work, capture_output=True,
                          text=True)
    assert proc.returncode == 0, proc.stderr
    proc = subprocess.run(["./check"], cwd=work, capture_output=True, text=True, timeout=60)
    assert proc.returncode == 0, proc.stderr
    rc, computed, stored, in_cert = proc.stdout.split()
    return int(rc), computed, stored, in_cert == "1"


def _edit_hex_literal_of_K(src: str) -> str:
    """The last hexadecimal digit of the first literal of K changed (one ulp-sized edit of one gain)."""
    m = re.search(r"static const double K\[\d+\] = \{\s*-?0x1\.[0-9a-f]*([0-9a-f])p[+-]\d+", src)
    assert m, "no hexadecimal literal in K"
    digit = m.group(1)
    return src[:m.start(1)] + ("0" if digit != "0" else "2") + src[m.end(1):]


def _edit_policy_entry(src: str) -> str:
    m = re.search(r"(static const \w+ policy\[\d+\] = \{\s*)(\d+)", src)
    assert m
    return src[:m.start(2)] + str(int(m.group(2)) + 1) + src[m.end(2):]


def _edit_macro_u0(src: str) -> str:
    m = re.search(r"#define U0 (\d+)\n", src)
    assert m
    return src[:m.start(1)] + str(int(m.group(1)) + 1) + src[m.end(1):]


@pytest.mark.parametrize("edit", [_edit_hex_literal_of_K, _edit_policy_entry, _edit_macro_u0],
                         ids=lambda f: f.__name__.strip("_"))
def test_c_check_tables_refuses_an_edited_source(solutions, tmp_path, edit):
    cc = c_compiler()
    running, _ = solutions
    export = running.export_controller(tmp_path / "ctrl", format="c")
    work = export.files["source"].parent
    digest = export.certificate["tables"]["sha256"]
    assert json.loads(export.files["certificate"].read_text())["tables"]["sha256"] == digest
    assert f'#define CTRL_TABLES_SHA256 "{digest}"' in export.files["header"].read_text()
    assert run_check(cc, work) == (0, digest, digest, True)         # CTRL_OK: C's SHA-256 is hashlib's
    src = export.files["source"].read_text()
    edited = edit(src)
    assert edited != src
    export.files["source"].write_text(edited)
    rc, computed, stored, in_cert = run_check(cc, work)
    assert rc == -3 and computed != digest and stored == digest     # CTRL_BAD_TABLES


def test_c_check_tables_refuses_a_header_of_another_export(solutions, tmp_path):
    cc = c_compiler()
    running, other = solutions
    export = running.export_controller(tmp_path / "ctrl", format="c")
    theirs = other.export_controller(tmp_path / "other" / "ctrl", format="c")
    shutil.copy(theirs.files["header"], export.files["header"])
    # (not -Werror: the foreign header's dimensions are not the source's; only the check is called)
    rc, computed, stored, in_cert = run_check(cc, export.files["source"].parent,
                                              flags=("-std=c99", "-O2", "-ffp-contract=off"))
    assert rc == -3 and computed == export.certificate["tables"]["sha256"]
    assert stored == theirs.certificate["tables"]["sha256"] != computed and not in_cert
