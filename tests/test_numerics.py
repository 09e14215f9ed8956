"""The numeric kernels: pinned before the libraries load, in every kind of process the project starts, and a
run whose libraries loaded other kernels refused in one line (flair_lib.base.numerics)."""

from __future__ import annotations

import json
import os
import subprocess
import sys
import textwrap

import pytest

from flair_lib.base import cache, numerics
from flair_lib.base.paths import repo_root

# A pin that differs from the project's in two libraries, and that this build of each has on any x86-64
# machine (OpenBLAS's dynamic list has no Prescott: it falls back to Katmai, so it could not be checked)
OTHER = {"OPENBLAS_CORETYPE": "Sandybridge", "ATEN_CPU_CAPABILITY": "default"}


def _env(**extra: str) -> dict[str, str]:
    env = {k: v for k, v in os.environ.items() if k not in numerics.PIN and k != numerics.VARIABLE}
    return {**env, "MUJOCO_GL": "egl", **extra}


def _told(report: dict, pin: dict[str, str]) -> None:
    k = report["kernels"]
    assert [b["architecture"] for b in k["openblas"]] == [pin["OPENBLAS_CORETYPE"]] * len(k["openblas"]) != []
    assert k["torch_cpu_capability"].lower() == pin["ATEN_CPU_CAPABILITY"].lower()
    assert not set(k["numpy_dispatch"]) - numerics.NUMPY_ALLOWED


def test_mode_and_pin_keep_what_the_environment_already_says():
    assert numerics.mode(dict(numerics.PIN)) == "pinned"
    assert numerics.mode({**numerics.PIN, **OTHER}) == "custom"
    assert numerics.mode({numerics.VARIABLE: "native"}) == "native"
    with pytest.raises(ValueError, match="FLAIR_NUMERICS: expected one of pinned, native, got 'fast'"):
        numerics.mode({numerics.VARIABLE: "fast"})
    env = {"OPENBLAS_CORETYPE": "Sandybridge"}
    assert numerics.pin_environment(env) == "custom" and env["OPENBLAS_CORETYPE"] == "Sandybridge"
    assert env["ATEN_CPU_CAPABILITY"] == "avx2"
    native = {numerics.VARIABLE: "native"}
    assert numerics.pin_environment(native) == "native" and set(native) == {numerics.VARIABLE}


def test_keys_stay_as_they_were_when_pinned_and_change_otherwise(monkeypatch):
    assert numerics.mode() == "pinned" and numerics.key_material() == {}
    pinned = cache.artefact_key("k", 1, {"a": 1})
    monkeypatch.setenv(numerics.VARIABLE, "native")
    native = cache.artefact_key("k", 1, {"a": 1})
    monkeypatch.setenv(numerics.VARIABLE, "pinned")
    monkeypatch.setenv("OPENBLAS_CORETYPE", "Sandybridge")
    custom = cache.artefact_key("k", 1, {"a": 1})
    assert len({pinned, native, custom}) == 3


def test_problems_name_the_library_and_the_variable():
    good = {"openblas": [{"library": "libscipy_openblas.so", "architecture": "Haswell"}],
            "torch_cpu_capability": "AVX2", "numpy_dispatch": ["X86_V3"]}
    assert numerics.problems(good, numerics.PIN) == []
    bad = {"openblas": [{"library": "libscipy_openblas.so", "architecture": "SkylakeX"}],
           "torch_cpu_capability": "AVX512", "numpy_dispatch": ["X86_V3", "X86_V4", "AVX512_ICL"]}
    lines = numerics.problems(bad, numerics.PIN)
    assert lines == ["OpenBLAS (libscipy_openblas.so) runs SkylakeX kernels, not OPENBLAS_CORETYPE=Haswell",
                     "torch runs AVX512 kernels, not ATEN_CPU_CAPABILITY=avx2",
                     "numpy runs X86_V4, AVX512_ICL kernels, which NPY_DISABLE_CPU_FEATURES="
                     "X86_V4,AVX512_ICL,AVX512_SPR should turn off"]
    assert numerics.problems(bad, {numerics.VARIABLE: "native"}) == []


def test_this_session_runs_the_pinned_kernels_and_records_them():
    rec = numerics.check()
    _told(rec, numerics.PIN)
    assert rec["mode"] == "pinned" and rec["versions"]["numpy"] and rec["versions"]["torch"]
    assert rec["cpu"]["simd"] in ("AVX2", "AVX-512")


def test_a_run_that_imported_numpy_first_is_refused_in_one_line():
    # numpy (and its OpenBLAS) load with their own choice; the environment then asks for another OpenBLAS
    # core, as it would ask for AVX2 on an AVX-512 machine: a results-writing run refuses before it starts
    code = textwrap.dedent("""
        import os, numpy
        os.environ["OPENBLAS_CORETYPE"] = "Sandybridge"
        from flair_lib.artifact.profiles import get_profile
        from flair_lib.artifact.results import Run
        Run("probe", get_profile("smoke"), root=os.environ["TMP_RESULTS"])
    """)
    out = subprocess.run([sys.executable, "-c", code], env=_env(TMP_RESULTS="/nonexistent"), capture_output=True,
                         text=True, timeout=120)
    assert out.returncode == 1
    last = out.stderr.strip().splitlines()[-1]
    assert last.startswith("flair_lib.base.numerics.NumericsError: OpenBLAS (")
    assert "runs " in last and "not OPENBLAS_CORETYPE=Sandybridge" in last and "FLAIR_NUMERICS=native" in last
    if numerics.cpu()["simd"] == "AVX-512":  # here the project's own pin is refused too, as a user would see it
        out = subprocess.run([sys.executable, "-m", "flair_lib", "numerics"], env=_env(), capture_output=True,
                             text=True, timeout=120)
        assert out.returncode == 0, out.stderr  # the CLI pins before numpy loads
        code = "import numpy; import flair_lib.base.numerics as n; n.check()"
        out = subprocess.run([sys.executable, "-c", code], env=_env(), capture_output=True, text=True, timeout=120)
        assert out.returncode == 1 and "not OPENBLAS_CORETYPE=Haswell" in out.stderr.splitlines()[-1]


PROBE = textwrap.dedent("""
    import json, os, sys
    import flair_lib
    from flair_lib.base import numerics
    out = sys.argv[1]
    kind = sys.argv[2]
    if kind == "papermill":
        import nbformat, papermill as pm
        nb = nbformat.v4.new_notebook(cells=[nbformat.v4.new_code_cell(
            f"from flair_lib.base import numerics; numerics.write_report({out + '/papermill.json'!r})")])
        nbformat.write(nb, out + "/probe.ipynb")
        pm.execute_notebook(out + "/probe.ipynb", out + "/probe.out.ipynb", kernel_name="python3",
                            progress_bar=False)
    elif kind == "lab":
        from jupyter_client.manager import start_new_kernel
        from flair_lib.artifact.publish.lab import lab_environment
        env = lab_environment()
        for k in ("JUPYTER_DATA_DIR", "JUPYTER_PREFER_ENV_PATH"):  # where the server finds its kernel specs
            os.environ[k] = env[k]
        # the pin only in the kernel spec: the server's environment without it
        env = {k: v for k, v in env.items() if k not in numerics.PIN and k != numerics.VARIABLE}
        km, kc = start_new_kernel(kernel_name="python3", env=env)
        try:
            kc.execute_interactive(f"from flair_lib.base import numerics; "
                                   f"numerics.write_report({out + '/lab.json'!r})", timeout=120)
        finally:
            kc.stop_channels()
            km.shutdown_kernel(now=True)
    elif kind == "task":
        from flair_lib.artifact.pipeline import parallel
        parallel.run_tasks(numerics.write_report, {"a": {"path": out + "/task.json"}}, "numerics probe")
    elif kind == "ray":
        from flair_lib.artifact.pipeline import ray_runner
        ray_runner.run_tasks(numerics.write_report, {"a": {"path": out + "/ray.json"}}, "numerics probe",
                             "local", 1)
""")


@pytest.mark.parametrize("kind", ["cli", "papermill", "lab", "task", "ray"])
def test_every_kind_of_process_runs_the_kernels_it_was_told_to(kind, tmp_path):
    """Under a deliberately different pin, given to the process that starts the others: the CLI, a papermill
    kernel, a lab kernel (the pin in its kernel spec only), a forkserver task worker and a Ray worker each
    report the kernels they were told to use. The project's own pin reaches them the same way."""
    if kind == "ray":
        pytest.importorskip("ray")
    pin = {**numerics.PIN, **OTHER}
    env = _env(**pin, FLAIR_CACHE=str(tmp_path / "cache"), FLAIR_TORCH_THREADS="1")
    if kind == "cli":
        out = subprocess.run([sys.executable, "-m", "flair_lib", "numerics", "--json"], env=env, cwd=repo_root(),
                             capture_output=True, text=True, timeout=300)
        assert out.returncode == 0, out.stderr
        report = json.loads(out.stdout)
    else:
        out = subprocess.run([sys.executable, "-c", PROBE, str(tmp_path), kind], env=env, cwd=repo_root(),
                             capture_output=True, text=True, timeout=300)
        assert out.returncode == 0, out.stderr[-3000:]
        report = json.loads((tmp_path / f"{kind}.json").read_text())
        assert report["pid"] != os.getpid()
    assert report["mode"] == "custom"
    _told(report, pin)


def test_the_makefile_exports_the_pin_from_the_same_table():
    script = str(repo_root() / "flair_lib" / "base" / "numerics.py")
    out = subprocess.run([sys.executable, script, "--make"], env=_env(), capture_output=True, text=True, check=True)
    assert out.stdout.split() == [f"{k}={v}" for k, v in numerics.PIN.items()]
    kept = subprocess.run([sys.executable, script, "--make"], env=_env(OPENBLAS_CORETYPE="Sandybridge"),
                          capture_output=True, text=True, check=True)
    assert "OPENBLAS_CORETYPE=Sandybridge" in kept.stdout.split()
    native = subprocess.run([sys.executable, script, "--make"], env=_env(FLAIR_NUMERICS="native"),
                            capture_output=True, text=True, check=True)
    assert native.stdout.strip() == ""
    made = subprocess.run(["make", "-s", "-n", "-p", "help"], cwd=repo_root(), env=_env(), capture_output=True,
                          text=True)
    assert "OPENBLAS_CORETYPE = Haswell" in made.stdout and "ATEN_CPU_CAPABILITY = avx2" in made.stdout
