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
        import os
        from fmpy import extract, read_model_description
        from fmpy.fmi1 import FMICallException
        from fmpy.fmi2 import FMU2Slave
        md = read_model_description("TestRanged.fmu")
        d = extract("TestRanged.fmu", unzipdir=os.path.abspath("TestRanged"))   # in the test's folder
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


def _check_plain_vectors(fast, ref):
    """Every plain vector of ``fast`` (input_vector/output_vector with plain=True, group) is read by the
    fmi2Get/SetReal fast paths as the attribute of each element's name, and get_vector gives what
    pythonfmu's own getters give on the reference instance ``ref``."""
    from pythonfmu import Fmi2Slave

    vr_of = {v.name: vr for vr, v in fast.vars.items()}
    get, put = fast._real_tables()
    for name, elements in fast._vnames.items():
        vrs = [vr_of[e] for e in elements]
        assert [get[vr] for vr in vrs] == [put[vr] for vr in vrs] == list(elements)   # the plain path
        assert fast.get_vector(name) == tuple(Fmi2Slave.get_real(ref, vrs)), name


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
        _check_plain_vectors(fast, ref)
    others = [vr for vr, v in fast.vars.items() if not isinstance(v, Real)]
    if others:
        with pytest.raises(TypeError, match="not of type Real"):
            fast.get_real([others[0]])
        with pytest.raises(TypeError, match="not of type Real"):
            fast.set_real([others[0]], [1.0])


def _plain_vector_classes():
    classes = []
    for cls in _facade_classes():
        if cls(instance_name="probe")._vnames:
            classes.append(cls)
    return classes


def _inputs(slave, k):
    """Input values for step ``k``: near the start values (inside every FMU's domain), different per step."""
    from pythonfmu.variables import Real

    return {vr: getattr(slave, v.name) * (1.0 + 0.01 * k) + 0.001 * k * (i + 1)
            for i, (vr, v) in enumerate((vr, v) for vr, v in slave.vars.items()
                                        if isinstance(v, Real) and v.name in slave._inputs)}


@pytest.mark.parametrize("serialize", [False, True])
@pytest.mark.parametrize("cls", _plain_vector_classes(), ids=lambda c: c.__name__)
def test_fmu_state_restores_plain_vector_elements(cls, serialize):
    """The elements of plain vectors are instance attributes, so the FMU state saves and restores them
    (and the core with them): after a restore every element is as saved (even when spoilt in between)
    and the continuation repeats."""
    s = cls(instance_name="state")
    s.setup_experiment(0.0, None, None)
    s.exit_initialization_mode()
    h = cls.default_step_size
    vectors = lambda: {name: s.get_vector(name) for name in s._vnames}   # noqa: E731

    def run(k0, n):
        rows = []
        for k in range(k0, k0 + n):
            values = _inputs(s, k)
            s.set_real(list(values), list(values.values()))
            assert s.do_step(k * h, h)
            rows.append(vectors())
        return rows

    run(0, 3)
    saved = vectors()
    state = s._get_fmu_state()
    if serialize:
        state = s._fmu_state_from_bytes(s._fmu_state_to_bytes(state))
    first = run(3, 4)
    for name, elements in s._vnames.items():   # whether or not they moved since: spoil every element
        s.set_vector(name, [1e9] * len(elements))
    s._set_fmu_state(state)
    assert vectors() == saved
    assert run(3, 4) == first


class _Vectors:
    """A facade with the same vectors as arrays or as plain vectors (``plain`` set on a subclass)."""

    plain = False
    description = "test facade with vectors"

    def define(self):
        self.input_vector("r", 3, "V", "set-point", start=0.5, plain=self.plain)
        self.input("k", 2.0, "1", "gain")
        self.output_vector("u", 3, "V", "k r", depends=("r[1]", "r[2]", "r[3]", "k"), plain=self.plain)
        self.output_vector("w", 1, "1", "one element", depends=(), plain=self.plain)
        self.output_vector("c", 2, "1", "computed", depends=("k",), compute=lambda i: self.k * (i + 1))

    def setup(self):
        self.step(0.0, 0.0)

    def step(self, t, h):
        if self.plain:
            self.set_vector("u", [self.k * v for v in self.get_vector("r")])
        else:
            self.u[:] = self.k * self.r


def _vector_slaves():
    from aicosim.facade import AicoSlave

    arrays = type("VecArrays", (_Vectors, AicoSlave), {"abstract": False})
    plain = type("VecPlain", (_Vectors, AicoSlave), {"abstract": False, "plain": True})
    return arrays(instance_name="a"), plain(instance_name="p")


def test_plain_vectors_have_the_array_forms_model_description_and_values():
    import re
    from xml.etree.ElementTree import tostring

    arrays, plain = _vector_slaves()
    xml = [re.sub(r'(guid|generationDateAndTime|modelName|modelIdentifier)="[^"]*"', "", tostring(s.to_xml()).decode())
           for s in (arrays, plain)]
    assert xml[0] == xml[1]
    for s in (arrays, plain):
        s.setup_experiment(0.0, None, None)
        s.exit_initialization_mode()
        vr = {v.name: r for r, v in s.vars.items()}
        s.set_real([vr["r[1]"], vr["r[3]"], vr["k"]], [1.0, -3.0, 4.0])
        assert s.do_step(0.0, 0.1)
    reads = [[vr for vr, v in s.vars.items() if v.name.startswith(("u[", "w[", "c["))] for s in (arrays, plain)]
    assert arrays.get_real(reads[0]) == plain.get_real(reads[1]) == [4.0, 2.0, -12.0, 0.0, 4.0, 8.0]


def test_plain_vector_reads_and_writes():
    _, s = _vector_slaves()
    assert s.get_vector("r") == (0.5, 0.5, 0.5) and s.get_vector("w") == (0.0,)   # one element: still a tuple
    s.set_vector("u", [7.0])                                       # fewer values: the first elements only
    assert s.get_vector("u") == (7.0, 0.0, 0.0)
    s.set_vector("u", (1.0, 2.0, 3.0))
    assert (s.__dict__["u[1]"], s.__dict__["u[2]"], s.__dict__["u[3]"]) == (1.0, 2.0, 3.0)
    with pytest.raises(ValueError, match="4 values for the 3 elements u\\[1\\], u\\[2\\], u\\[3\\]"):
        s.set_vector("u", [1.0, 2.0, 3.0, 4.0])
    assert s.get_vector("u") == (1.0, 2.0, 3.0)
    s.group("ru", ["r[2]", "u[3]", "k"])                           # a group of any plain scalar variables
    assert s.get_vector("ru") == (0.5, 3.0, 2.0)
    for names, why in ((["c[1]"], "not plain scalar variables"), (["nothing"], "not plain scalar variables"),
                       ([], "no elements"), (["k"], "defined twice")):
        with pytest.raises(ValueError, match=why):
            s.group("ru" if why == "defined twice" else "bad", names)
