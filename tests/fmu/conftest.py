"""FMU tier: one plant FMU exported per session (``cvt-sim fmu export``) and an fmpy master around it.

The export settles briefly (``SHORT_SETTLE``): these tests check the FMI layer against the core on the same
settled state, not the settling, so a state that is not yet stationary serves as well and keeps the tier
within a minute of CPU.
"""
from __future__ import annotations

import json
import shutil
import zipfile
from pathlib import Path

import pytest

pytest.importorskip("fmpy")
pytest.importorskip("pythonfmu3")

# torque-driven primary (the default scenario commands an input torque), no load torque at the start
TORQUE_DRIVE = ["drive.primary_mode=torque", "drive.load_torque_Nm=0"]
SHORT_SETTLE = ["initial.settle_time_s=0.005", "initial.settle_max_time_s=0.005", "initial.settle_window_s=0.005"]
EXPORT_CONFIG = "physical_involute"
DEFAULT_STOP_S = 0.01          # the default experiment: ten 1 ms communication steps


@pytest.fixture(scope="session")
def plant_fmu(tmp_path_factory) -> Path:
    from cvt_sim.cli import main
    out = tmp_path_factory.mktemp("fmu") / "cvt_plant.fmu"
    args = ["fmu", "export", "--config", EXPORT_CONFIG, "--out", str(out), "--stop-time", str(DEFAULT_STOP_S),
            "--quiet"]
    for s in TORQUE_DRIVE + SHORT_SETTLE:
        args += ["--set", s]
    assert main(args) == 0, "cvt-sim fmu export failed"
    return out


@pytest.fixture(scope="session")
def fmu_data(plant_fmu, tmp_path_factory) -> Path:
    """The export's data folder (configuration, overrides, settled state) unpacked from the FMU's resources."""
    d = tmp_path_factory.mktemp("fmu_data")
    with zipfile.ZipFile(plant_fmu) as z:
        for name in z.namelist():
            if name.startswith("resources/cvt_plant_data/"):
                z.extract(name, d)
    return d / "resources" / "cvt_plant_data"


@pytest.fixture(scope="session")
def fmu_meta(fmu_data) -> dict:
    return json.loads((fmu_data / "export.json").read_text(encoding="utf-8"))


class Master:
    """A minimal FMI 3.0 co-simulation master on fmpy's low-level API, with its log captured."""

    def __init__(self, fmu_path: Path, name: str = "plant"):
        from fmpy import extract, read_model_description
        from fmpy.fmi3 import FMU3Slave, fmi3LogMessageCallback  # noqa: F401
        self.md = read_model_description(str(fmu_path))
        self.dir = extract(str(fmu_path))
        self.vars = {v.name: v for v in self.md.modelVariables}
        self.vr = {n: v.valueReference for n, v in self.vars.items()}
        self.outputs = [v.name for v in self.md.modelVariables if v.causality == "output"]
        self.inputs = [v.name for v in self.md.modelVariables if v.causality == "input"]
        self.log: list[tuple[int, str]] = []
        self.fmu = FMU3Slave(guid=self.md.guid, unzipDirectory=self.dir,
                             modelIdentifier=self.md.coSimulation.modelIdentifier, instanceName=name)
        self.fmu.instantiate(loggingOn=True, logMessage=self._on_log)

    def _on_log(self, env, status, category, message):
        self.log.append((int(status), message.decode(errors="replace")))

    def messages(self, min_status: int = 0) -> str:
        return "\n".join(m for s, m in self.log if s >= min_status)

    def init(self) -> None:
        self.fmu.enterInitializationMode()
        self.fmu.exitInitializationMode()

    def get(self, names) -> list[float]:
        return self.fmu.getFloat64([self.vr[n] for n in names])

    def set(self, values: dict[str, float]) -> None:
        self.fmu.setFloat64([self.vr[n] for n in values], list(values.values()))

    def close(self) -> None:
        try:
            self.fmu.freeInstance()
        finally:
            shutil.rmtree(self.dir, ignore_errors=True)


@pytest.fixture
def master(plant_fmu):
    made: list[Master] = []

    def make(name: str = "plant") -> Master:
        m = Master(plant_fmu, name)
        made.append(m)
        return m
    yield make
    for m in made:
        m.close()
