"""Issue 33: a seed trains the same bits whatever the machine's kernels, threads or the user's
variables say (the numerics policy, `stages.numerics`), and a run says what it depended on.

The two trainings run in fresh processes: the instruction-set variables are read once, before
torch's first operation. The control shows that the same conditions do change the model
without the policy, so the first test can fail."""

from __future__ import annotations

import importlib.util
import json
from pathlib import Path

import pytest

from stages import numerics
from swingctl.learn.train import load_dataset, settings_for, train_all

ROOT = Path(__file__).resolve().parents[2]
# what differs between this machine and another, or between two users' shells
AS_IS: tuple[dict[str, str], int] = ({}, 1)
ELSEWHERE: tuple[dict[str, str], int] = (
    {"ATEN_CPU_CAPABILITY": "default", "ONEDNN_MAX_CPU_ISA": "SSE41", "MKL_CBWR": "AVX2"},
    2,  # torch threads in the caller
)


def _bench():
    spec = importlib.util.spec_from_file_location("numerics_bench", ROOT / "benchmarks/numerics.py")
    assert spec is not None and spec.loader is not None
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


def _hashes(dataset: Path, mode: dict[str, str]) -> list[str]:
    bench = _bench()
    return [
        str(bench.train_once(str(dataset), "combined", 3, {**mode, **env}, threads)["hash"])
        for env, threads in (AS_IS, ELSEWHERE)
    ]


needs_avx2 = pytest.mark.skipif(
    "avx2" not in numerics.cpu_flags(), reason="the control compares torch's AVX2 kernels"
)


def test_conditions_that_should_not_matter_train_the_same_bits(small_dataset: Path) -> None:
    here, elsewhere = _hashes(small_dataset, {})
    assert here == elsewhere


@needs_avx2
def test_without_the_policy_the_same_conditions_train_another_model(small_dataset: Path) -> None:
    here, elsewhere = _hashes(small_dataset, {numerics.SWITCH: "native"})
    assert here != elsewhere


def test_the_policy_replaces_the_users_variables_and_native_leaves_them() -> None:
    env = {"ATEN_CPU_CAPABILITY": "default", "MKL_CBWR": "AVX2"}
    set_ = numerics.pin_environment(env)
    assert env["MKL_CBWR"] == "COMPATIBLE,STRICT" == set_["MKL_CBWR"]
    assert env["ONEDNN_MAX_CPU_ISA"] == "AVX2"
    assert env["ATEN_CPU_CAPABILITY"] == numerics.environment_policy()["ATEN_CPU_CAPABILITY"]
    native = {numerics.SWITCH: "native", "MKL_CBWR": "AVX2"}
    assert numerics.pin_environment(native) == {} and native["MKL_CBWR"] == "AVX2"
    # torch's AVX2 build needs AVX2 and FMA; any other x86-64 gets the plain build
    assert numerics.environment_policy(frozenset({"sse2"}))["ATEN_CPU_CAPABILITY"] == "default"
    assert numerics.environment_policy(frozenset({"avx2", "fma"}))["ATEN_CPU_CAPABILITY"] == "avx2"


def test_a_run_records_what_its_numbers_depend_on(small_dataset: Path, tmp_path: Path) -> None:
    settings = settings_for(load_dataset(small_dataset), epochs=1)
    train_all(small_dataset, tmp_path, ("none",), ("seen",), settings)
    run = tmp_path / "none-seen"
    meta = json.loads((run / "meta.json").read_text())["numerics"]
    assert meta["policy"] == numerics.POLICY
    assert meta["environment"]["MKL_CBWR"] == "COMPATIBLE,STRICT"
    assert meta["torch"]["cpu_capability"] in ("AVX2", "DEFAULT")
    assert meta["torch"]["mkl_branch"] in ("COMPATIBLE", None)
    assert meta["torch"]["training_threads"] == 1
    assert any("Math Kernel Library" in line for line in meta["torch"]["build"])
    config = json.loads((run / "config.json").read_text())
    assert config["numerics"] == numerics.POLICY
    # a run of another policy (or of none: trained before it) is another run: not reused
    assert train_all(small_dataset, tmp_path, ("none",), ("seen",), settings)[0].get("cached")
    (run / "config.json").write_text(json.dumps({**config, "numerics": "native"}))
    again = train_all(small_dataset, tmp_path, ("none",), ("seen",), settings)[0]
    assert not again.get("cached")
    assert json.loads((run / "config.json").read_text())["numerics"] == numerics.POLICY


def test_the_runtime_half_sets_torchs_flags_and_restores_them() -> None:
    import torch

    def flags() -> tuple[int, bool, bool]:
        return (
            torch.get_num_threads(),
            torch._C._get_mkldnn_enabled(),
            torch._C._get_nnpack_enabled(),
        )

    before = flags()
    with numerics.pinned():
        assert flags() == (1, True, False)  # oneDNN for the convolutions, no NNPACK
        with numerics.native_lstm():
            assert not torch._C._get_mkldnn_enabled()  # the LSTM: torch's own cell
        assert torch._C._get_mkldnn_enabled()
    assert flags() == before
