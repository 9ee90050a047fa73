"""``cvt-sim fmu export``: build the plant FMU (FMI 3.0 co-simulation, pythonfmu3).

The export settles the plant once (or takes a settled state, ``--load-state``) and stores in the FMU's
resources: the configuration file, the ``--set`` overrides, the settled state and the inputs it was balanced
with.  An instance whose parameters are left as exported starts from that state in ``exitInitializationMode``
(the step-limit check only, about a second); one with other parameters settles anew.

pythonfmu3 0.3.4 writes a model description that needs two repairs, done here on the XML inside the zip:
``CoSimulation/@canHandleVariableCommunicationStepSize`` takes the value of the last common option instead of
its own (a loop-variable slip in ``Fmi3SlaveBase.to_xml``), and the FMU's step rule (a constant communication
step) must be declared.  The result is checked with fmpy's validation before the file is written.
"""
from __future__ import annotations

import json
import os
import shutil
import tempfile
import zipfile
from dataclasses import dataclass
from pathlib import Path
from typing import Callable
from xml.etree import ElementTree as ET

from .. import __version__
from ..model import ChainModel, ChainState
from ..params import Config, ConfigError, load_config
from ..simulate import Simulator
from .plant import CONFIG_FILE, DATA_DIR, META_FILE, STATE_FILE

MODEL_IDENTIFIER = "cvt_plant"        # the slave class in cvt_plant.py: the binaries' and the model's name
DEFAULT_STEP_S = 1e-3                 # default experiment's communication step: the ROS node's control period
DEFAULT_STOP_S = 1.0                  # default experiment's length
# CoSimulation capabilities as the FMU implements them
COSIM_ATTRIBUTES = {
    "canHandleVariableCommunicationStepSize": "false",   # the first step fixes the plant step (plant.py)
    "canGetAndSetFMUState": "false",
    "canSerializeFMUState": "false",
    "canBeInstantiatedOnlyOncePerProcess": "false",
    "needsExecutionTool": "true",                        # the host's Python with cvt_sim (docs/fmu.md)
}


@dataclass(frozen=True)
class ExportReport:
    path: Path
    config: str
    settle: str
    n_inputs: int
    n_outputs: int
    n_parameters: int
    problems: tuple[str, ...]       # fmpy's validation findings (empty: valid)


def export_fmu(config: str | Path, out: str | Path, *, overrides: dict[str, str] | None = None,
               load_state: str | Path | None = None, stop_time: float = DEFAULT_STOP_S,
               step_size: float = DEFAULT_STEP_S, progress: Callable[[float], None] | None = None) -> ExportReport:
    """Build ``out`` (a ``.fmu``) for configuration ``config`` with ``overrides`` (``--set`` strings, SI)."""
    out = Path(out)
    if out.suffix != ".fmu":
        raise ValueError(f"--out {out}: expected a .fmu file")
    for name, v in (("--stop-time", stop_time), ("--step", step_size)):
        if not (v > 0 and v == v and v != float("inf")):
            raise ValueError(f"{name} must be a positive number, got {v}")
    overrides = dict(overrides or {})
    cfg = load_config(config, overrides)
    sim = _settled(cfg, load_state, progress)
    with tempfile.TemporaryDirectory(prefix="cvt_fmu_") as tmp:
        tmp = Path(tmp)
        data = tmp / DATA_DIR
        data.mkdir()
        shutil.copyfile(cfg.source_file, data / CONFIG_FILE)
        sim.state.save(data / STATE_FILE, sim.model, sim.inputs)
        settle = sim.settle_report.summary() if sim.settle_report else f"settled state from {load_state}"
        meta = {"cvt_sim_version": __version__, "config": cfg.name, "config_file": Path(cfg.source_file).name,
                "overrides": overrides, "settled_inputs": sim.inputs.u.tolist(), "model_digest": sim.model.digest(),
                "settle": settle, "step_limit": sim.limit.as_dict() if sim.limit else None,
                "default_experiment": {"start_time": 0.0, "stop_time": float(stop_time),
                                       "step_size": float(step_size)}}
        (data / META_FILE).write_text(json.dumps(meta, indent=1), encoding="utf-8")
        script = tmp / f"{MODEL_IDENTIFIER}.py"
        shutil.copyfile(Path(__file__).with_name(f"{MODEL_IDENTIFIER}.py"), script)
        from pythonfmu3.builder import FmuBuilder
        built = FmuBuilder.build_FMU(script, dest=tmp / "build", project_files=[data])
        _repair_model_description(built)
        problems = tuple(validate(built))
        if problems:
            raise RuntimeError(f"the built FMU's model description is not valid: {'; '.join(problems)}")
        md = _model_description(built)
        out.parent.mkdir(parents=True, exist_ok=True)
        part = out.with_name(out.name + ".partial")
        shutil.copyfile(built, part)
        os.replace(part, out)
    counts = {c: sum(1 for v in md.find("ModelVariables") if v.get("causality") == c)
              for c in ("input", "output", "parameter")}
    return ExportReport(out, cfg.name, settle, counts["input"], counts["output"], counts["parameter"], problems)


def _settled(cfg: Config, load_state, progress) -> Simulator:
    if load_state is None:
        return Simulator.from_config(cfg, progress=progress)
    model = ChainModel.from_config(cfg)
    state = ChainState.load(load_state, model)
    inputs = ChainState.load_inputs(load_state)
    if inputs is None:
        raise ConfigError(f"--load-state {load_state}: saved without its inputs; save it with cvt-sim run "
                          "--save-state (which stores the balanced pressures)")
    return Simulator.from_config(cfg, settled=state, inputs=inputs)


def _model_description(fmu: Path) -> ET.Element:
    with zipfile.ZipFile(fmu) as z:
        return ET.fromstring(z.read("modelDescription.xml"))


def _repair_model_description(fmu: Path) -> None:
    """Rewrite ``modelDescription.xml`` in the zip with the CoSimulation capabilities the FMU implements."""
    root = _model_description(fmu)
    cs = root.find("CoSimulation")
    if cs is None:
        raise RuntimeError("pythonfmu3 wrote no CoSimulation element")
    for k, v in COSIM_ATTRIBUTES.items():
        cs.set(k, v)
    for el in root.iter():           # drop pythonfmu3's pretty-printing before indenting once
        if el.text is not None and not el.text.strip():
            el.text = None
        if el.tail is not None and not el.tail.strip():
            el.tail = None
    ET.indent(root, "  ")
    xml = ET.tostring(root, encoding="UTF-8", xml_declaration=True)
    tmp = fmu.with_name(fmu.name + ".rewrite")
    with zipfile.ZipFile(fmu) as zin, zipfile.ZipFile(tmp, "w", zipfile.ZIP_DEFLATED) as zout:
        for item in zin.infolist():
            if item.filename == "modelDescription.xml":
                zout.writestr("modelDescription.xml", xml)
            else:
                zout.writestr(item, zin.read(item.filename))
    os.replace(tmp, fmu)


def validate(fmu: str | Path) -> list[str]:
    """fmpy's checks of the model description (schema and structure), as messages; empty when valid."""
    from fmpy.validation import validate_fmu
    return [str(p) for p in validate_fmu(str(fmu))]
