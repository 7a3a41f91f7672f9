"""The facade base as any FMI importer sees it (fmpy directly, no aicosim master)."""
from __future__ import annotations

import numpy as np
import pytest
from fmpy import extract, read_model_description
from fmpy.fmi1 import FMICallException
from fmpy.fmi2 import FMU2Slave, fmi2CallbackFunctions, fmi2CallbackLoggerTYPE

MESSAGES: list[tuple[str, int, str]] = []


def _logger(env, instance, status, category, message):
    MESSAGES.append((instance.decode(), status, message.decode()))


_CALLBACKS = fmi2CallbackFunctions()
_CALLBACKS.logger = fmi2CallbackLoggerTYPE(_logger)


@pytest.fixture
def open_fmu(test_build, tmp_path):
    opened = []

    def make(name, instance="inst"):
        path = test_build.fmus[name]
        md = read_model_description(str(path))
        fmu = FMU2Slave(guid=md.guid, unzipDirectory=extract(str(path), unzipdir=str(tmp_path / instance)),
                        modelIdentifier=name, instanceName=instance)
        fmu.instantiate(loggingOn=True, callbacks=_CALLBACKS)
        fmu.setupExperiment(startTime=0.0)
        fmu.enterInitializationMode()
        opened.append(fmu)
        vr = {v.name: v.valueReference for v in md.modelVariables}
        return fmu, vr

    MESSAGES.clear()
    yield make
    for fmu in opened:          # free every instance (safe after fatal too, see the last test)
        for call in (fmu.terminate, fmu.freeInstance):
            try:
                call()
            except FMICallException:
                pass


def test_parameter_out_of_range_is_an_fmi_error_naming_it(open_fmu):
    fmu, vr = open_fmu("TestRanged", "r1")
    fmu.setReal([vr["a"]], [0.0])        # a must be in (0, 10]
    fmu.setInteger([vr["n"]], [9])       # n must be in [1, 5]
    with pytest.raises(FMICallException) as e:
        fmu.exitInitializationMode()
    assert e.value.status >= 3
    errors = [m for (i, s, m) in MESSAGES if i == "r1" and s == 3]
    assert "[r1] invalid parameter a = 0.0: must be in (0, 10]" in errors
    assert "[r1] invalid parameter n = 9: must be in [1, 5]" in errors


def test_cross_parameter_check(open_fmu):
    fmu, vr = open_fmu("TestRanged", "r2")
    fmu.setInteger([vr["n"]], [5])
    fmu.setReal([vr["a"]], [7.0])
    with pytest.raises(FMICallException):
        fmu.exitInitializationMode()
    assert any("n = 5 needs a < 5" in m for (_i, s, m) in MESSAGES if s == 3)


def test_valid_parameters_pass_and_outputs_follow_inputs_in_init_mode(open_fmu):
    fmu, vr = open_fmu("TestRanged", "r3")
    fmu.setReal([vr["a"]], [2.5])
    fmu.setReal([vr["u"]], [4.0])
    assert fmu.getReal([vr["y"]]) == [10.0]      # InitialUnknowns are computed in initialisation mode
    fmu.exitInitializationMode()
    fmu.setReal([vr["u"]], [2.0])
    fmu.doStep(0.0, 0.1)
    assert fmu.getReal([vr["y"]]) == [5.0]
    assert not [m for m in MESSAGES if m[1] >= 2]


def test_exception_in_do_step_is_an_error_with_the_traceback(open_fmu):
    fmu, vr = open_fmu("TestRamp", "ramp")
    fmu.setInteger([vr["fault"]], [2])
    fmu.setReal([vr["fault_time"]], [0.2])
    fmu.exitInitializationMode()
    fmu.doStep(0.0, 0.1)
    with pytest.raises(FMICallException) as e:
        fmu.doStep(0.1, 0.1)
    assert e.value.status >= 2
    text = "\n".join(m for (_i, s, m) in MESSAGES if s == 3)
    assert "[ramp] t=0.1 s: unexpected exception in do_step" in text
    assert "ZeroDivisionError: injected test exception" in text
    assert "Traceback (most recent call last)" in text


def test_model_error_is_reported_as_its_message(open_fmu):
    fmu, vr = open_fmu("TestRamp", "ramp2")
    fmu.setInteger([vr["fault"]], [3])
    fmu.setReal([vr["fault_time"]], [0.0])
    fmu.exitInitializationMode()
    with pytest.raises(FMICallException):
        fmu.doStep(0.0, 0.1)
    assert ("ramp2", 3, "[ramp2] t=0 s: injected model error: state left its domain") in MESSAGES


def test_serialized_fmu_state_restores_numpy_state_exactly(open_fmu):
    fmu, vr = open_fmu("TestWalk", "walk")
    fmu.setReal([vr["sigma"]], [1.0])
    fmu.exitInitializationMode()
    xs = [vr["x[1]"], vr["x[2]"], vr["x[3]"]]
    for i in range(5):
        fmu.doStep(i * 0.1, 0.1)
    state = fmu.getFMUstate()
    blob = fmu.serializeFMUstate(state)
    later = []
    for i in range(5, 10):
        fmu.doStep(i * 0.1, 0.1)
        later.append(fmu.getReal(xs))
    restored = fmu.deSerializeFMUstate(blob)
    fmu.setFMUstate(restored)
    again = []
    for i in range(5, 10):
        fmu.doStep(i * 0.1, 0.1)
        again.append(fmu.getReal(xs))
    assert np.array_equal(later, again)
    assert np.ptp(np.array(later)[:, 0]) > 0.1


@pytest.mark.parametrize("serialize", [False, True])
def test_fmu_state_holds_facade_attributes_nobody_declared(open_fmu, serialize):
    """A facade that keeps state in its own attributes (an array updated in place, an attribute
    created mid-run) is saved and restored whole: the base snapshots every instance attribute,
    so there is no list to forget an attribute in."""
    fmu, vr = open_fmu("TestForgetful", f"forget{int(serialize)}")
    fmu.exitInitializationMode()
    u, y = vr["u"], vr["y"]

    def run(k0, inputs):
        out = []
        for k, value in enumerate(inputs, k0):
            fmu.setReal([u], [value])
            fmu.doStep(k * 0.1, 0.1)
            out.append(fmu.getReal([y])[0])
        return out

    run(0, [0.1, 0.2, 0.3])
    state = fmu.getFMUstate()
    if serialize:
        state = fmu.deSerializeFMUstate(fmu.serializeFMUstate(state))
    ramp = [0.4, 0.6, 0.8, 1.0]
    first = run(3, ramp)                      # creates _t_on at t = 0.4
    fmu.setFMUstate(state)
    again = run(3, ramp)
    fmu.setFMUstate(state)
    low = run(3, [0.0, 0.0, 0.0, 0.0])        # _t_on must not survive the restore
    assert first == again
    assert first[-1] == pytest.approx(0.6 + 0.8 + 1.0 + 0.2)     # the time since t_on = 0.4 counts
    assert low == pytest.approx([0.5, 0.3, 0.0, 0.0])           # history 0.3 0.2 0.1 restored, no t_on


def test_freeing_an_instance_after_a_fatal_parameter_error_is_safe(test_build, tmp_path):
    """pythonfmu 0.7 releases its references twice after an exception; the facade pays for it.

    Without the facade's extra references this loop corrupts the heap within a
    few iterations (a segmentation fault), as it did inside libcosim and ecos.
    """
    import shutil
    import subprocess
    import sys
    import textwrap

    shutil.copy(test_build.fmus["TestRanged"], tmp_path / "TestRanged.fmu")
    code = textwrap.dedent('''
        import gc
        from fmpy import extract, read_model_description
        from fmpy.fmi1 import FMICallException
        from fmpy.fmi2 import FMU2Slave
        md = read_model_description("TestRanged.fmu")
        d = extract("TestRanged.fmu")
        vr = {v.name: v.valueReference for v in md.modelVariables}
        fatal = 0
        for i in range(150):
            f = FMU2Slave(guid=md.guid, unzipDirectory=d, modelIdentifier="TestRanged", instanceName=f"r{i}")
            f.instantiate(); f.setupExperiment(startTime=0.0); f.enterInitializationMode()
            f.setReal([vr["a"]], [0.0])
            try:
                f.exitInitializationMode()
            except FMICallException as e:
                fatal += e.status == 4
            try:
                f.terminate()
            except FMICallException:
                pass
            f.freeInstance()
            gc.collect()
        print(fatal, flush=True)
        import os; os._exit(0)   # skip pythonfmu's exit-time double destruction
        ''')
    r = subprocess.run([sys.executable, "-c", code], cwd=tmp_path, capture_output=True, text=True, timeout=300)
    assert r.returncode == 0, r.stderr[-2000:]
    assert r.stdout.strip().splitlines()[-1] == "150"
    # fmpy's default logger prints what reaches it: errors do even without debug logging (the shim)
    assert r.stdout.count("invalid parameter a = 0.0: must be in (0, 10]") == 150


def test_decimation_advances_every_nth_step_and_holds_outputs(open_fmu):
    """decimation = 3: the model steps at calls 0, 3, 6, ... over 3 steps; outputs held in between."""
    fmu, vr = open_fmu("TestCounter", "dec")
    fmu.setInteger([vr["decimation"]], [3])
    fmu.exitInitializationMode()
    seen = []
    for k in range(7):
        fmu.setReal([vr["u"]], [float(k)])
        fmu.doStep(0.1 * k, 0.1)
        seen.append(fmu.getReal([vr["n"], vr["t_last"], vr["h_last"], vr["u_seen"]]))
    n, t_last, h_last, u_seen = np.array(seen).T
    assert list(n) == [1, 1, 1, 2, 2, 2, 3]
    np.testing.assert_allclose(t_last, [0, 0, 0, 0.3, 0.3, 0.3, 0.6], atol=1e-15)
    np.testing.assert_allclose(h_last, 0.3, rtol=1e-12)
    assert list(u_seen) == [0, 0, 0, 3, 3, 3, 6]      # inputs are sampled when the model steps


def _facade_classes():
    import importlib
    import inspect
    from pathlib import Path

    from aicosim.facade import AicoSlave

    root = Path(__file__).resolve().parent.parent
    classes = []
    for pkg in ("controllers", "plants"):
        for f in sorted((root / pkg).glob("*_fmu.py")):
            mod = importlib.import_module(f"aicosim.{pkg}.{f.stem}")
            classes += [c for _, c in inspect.getmembers(mod, inspect.isclass)
                        if issubclass(c, AicoSlave) and c.__module__ == mod.__name__ and not c.__dict__.get("abstract")]
    return classes


@pytest.mark.parametrize("cls", _facade_classes(), ids=lambda c: c.__name__)
def test_fast_get_and_set_real_equal_pythonfmus_for_every_fmu(cls):
    """The facade's fmi2GetReal/fmi2SetReal fast paths (issue 18) against pythonfmu's own, every Real."""
    from pythonfmu import Fmi2Slave
    from pythonfmu.variables import Real

    fast, ref = cls(instance_name="fast"), cls(instance_name="ref")
    for s in (fast, ref):
        s.setup_experiment(0.0, None, None)
        s.exit_initialization_mode()
    reals = [vr for vr, v in fast.vars.items() if isinstance(v, Real)]
    inputs = [vr for vr in reals if fast.vars[vr].name in fast._inputs]
    values = [0.1 * (i + 1) for i in range(len(inputs))]
    h = cls.default_step_size
    for k in range(3):
        fast.set_real(inputs, values)
        Fmi2Slave.set_real(ref, inputs, values)
        assert fast.do_step(k * h, h) == ref.do_step(k * h, h)              # (an input out of range: both fail)
        whole = fast.get_real(reals)
        assert whole == Fmi2Slave.get_real(ref, reals)                       # every Real at once
        assert [fast.get_real([vr])[0] for vr in reals] == whole              # one by one (cached readers)
        assert fast.get_real(reals[::-1]) == whole[::-1]
    others = [vr for vr, v in fast.vars.items() if not isinstance(v, Real)]
    if others:
        with pytest.raises(TypeError, match="not of type Real"):
            fast.get_real([others[0]])
        with pytest.raises(TypeError, match="not of type Real"):
            fast.set_real([others[0]], [1.0])
