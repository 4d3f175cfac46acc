"""The FMI host layer (:mod:`cosim.engine.fmi`): archive limits and zip-slip, the model
description's refusals (fmiVersion, modelIdentifier, co-simulation, files that are no FMU), the
checked level's exceptions, no call after fatal, and FMI 3.0 through a tiny C FMU built here from
``tests/fmihost`` (x' = k u, every FMI 3.0 type, FMU state, misbehaviour on request)."""

from __future__ import annotations

import ctypes
import os
import re
import subprocess
import sys
import zipfile
from pathlib import Path

import pytest

from cosim.engine import fmi
from cosim.engine.errors import CosimError
from cosim.engine.fmi import AfterFatal, FmuUnreadable, LogSink, StepResult

HERE = Path(__file__).resolve().parent / "fmihost"
TOKEN = "{f3e1a7c2-0000-4000-8000-000000000003}"


# =========================================================================== helpers

def _md2(version: str | None = "2.0", ident: str = "Toy", cs: bool = True, me: bool = False) -> str:
    v = f' fmiVersion="{version}"' if version is not None else ""
    parts = [f'<?xml version="1.0" encoding="UTF-8"?>\n<fmiModelDescription{v} modelName="Toy" guid="{{1}}">']
    if cs:
        parts.append(f'  <CoSimulation modelIdentifier="{ident}"/>')
    if me:
        parts.append(f'  <ModelExchange modelIdentifier="{ident}"/>')
    parts.append('  <ModelVariables>\n    <ScalarVariable name="x" valueReference="0" causality="output" '
                 'variability="continuous" initial="exact"><Real start="0"/></ScalarVariable>\n  </ModelVariables>')
    parts.append('  <ModelStructure><Outputs><Unknown index="1"/></Outputs></ModelStructure>\n</fmiModelDescription>')
    return "\n".join(parts)


def _fmu(path: Path, md: str, extra: dict[str, bytes] | None = None) -> Path:
    with zipfile.ZipFile(path, "w", zipfile.ZIP_DEFLATED) as z:
        z.writestr("modelDescription.xml", md)
        for name, data in (extra or {}).items():
            z.writestr(name, data)
    return path


def _one_line(exc: BaseException, *needles: str) -> str:
    text = str(exc)
    assert "\n" not in text, text
    for n in needles:
        assert n in text, (n, text)
    return text


# =========================================================================== archive limits

def test_a_zip_bomb_is_refused_before_a_byte_is_written(tmp_path):
    """3 GiB of zeros in one member (about 3 MB compressed): refused on the central directory."""
    bomb = tmp_path / "Bomb.fmu"
    chunk = bytes(1 << 24)
    with zipfile.ZipFile(bomb, "w", zipfile.ZIP_DEFLATED, compresslevel=1) as z:
        z.writestr("modelDescription.xml", _md2())
        with z.open("resources/zeros.bin", "w", force_zip64=True) as f:
            for _ in range(3 * 64):  # 3 GiB in 16 MiB chunks
                f.write(chunk)
    assert bomb.stat().st_size < 40 << 20
    dest = tmp_path / "out"
    dest.mkdir()
    with pytest.raises(FmuUnreadable) as e:
        fmi.extract(bomb, dest)
    _one_line(e.value, str(bomb), "resources/zeros.bin", str(3 << 30), "COSIM_MAX_FMU_BYTES")
    assert list(dest.iterdir()) == []
    with pytest.raises(FmuUnreadable, match="zeros.bin"):
        fmi.read_description(bomb)


def test_too_many_members_and_a_bad_ratio_are_refused(tmp_path, monkeypatch):
    many = _fmu(tmp_path / "Many.fmu", _md2(), {f"resources/{i}.txt": b"x" for i in range(30)})
    monkeypatch.setenv("COSIM_MAX_FMU_MEMBERS", "20")
    with pytest.raises(FmuUnreadable) as e:
        fmi.extract(many, tmp_path)
    _one_line(e.value, "31 members", "limit of 20", "COSIM_MAX_FMU_MEMBERS")
    monkeypatch.delenv("COSIM_MAX_FMU_MEMBERS")
    fmi.extract(many, tmp_path / "many")  # within the default limits
    assert (tmp_path / "many" / "resources" / "29.txt").read_bytes() == b"x"

    dense = _fmu(tmp_path / "Dense.fmu", _md2(), {"resources/z.bin": bytes(8 << 20)})
    with pytest.raises(FmuUnreadable) as e:
        fmi.extract(dense, tmp_path)
    _one_line(e.value, "resources/z.bin", str(8 << 20), "compression ratio above 200", "COSIM_MAX_FMU_RATIO")
    monkeypatch.setenv("COSIM_MAX_FMU_RATIO", "1e6")
    fmi.extract(dense, tmp_path / "dense")
    assert (tmp_path / "dense" / "resources" / "z.bin").stat().st_size == 8 << 20
    monkeypatch.setenv("COSIM_MAX_FMU_RATIO", "-1")
    with pytest.raises(FmuUnreadable, match="COSIM_MAX_FMU_RATIO='-1' must be positive"):
        fmi.limits()


@pytest.mark.parametrize("member", ["../evil.txt", "resources/../../evil.txt", "/tmp/evil.txt", "C:/evil.txt"])
def test_members_outside_the_folder_are_refused(tmp_path, member):
    fmu = tmp_path / "Slip.fmu"
    with zipfile.ZipFile(fmu, "w") as z:
        z.writestr("modelDescription.xml", _md2())
        z.writestr(zipfile.ZipInfo(member), b"owned")
    dest = tmp_path / "a" / "b"
    dest.mkdir(parents=True)
    with pytest.raises(FmuUnreadable) as e:
        fmi.extract(fmu, dest)
    _one_line(e.value, repr(member), "outside the archive's folder")
    assert list(dest.iterdir()) == [] and not (tmp_path / "evil.txt").exists() and not (tmp_path / "a" / "evil.txt").exists()


# =========================================================================== the model description

@pytest.mark.parametrize("ident", ["../../lib/evil", "/usr/lib/libc", "a/b", "a.b", "1abc", ""])
def test_a_model_identifier_must_be_a_c_identifier(tmp_path, ident):
    fmu = _fmu(tmp_path / "Ident.fmu", _md2(ident=ident))
    with pytest.raises(FmuUnreadable) as e:
        fmi.read_description(fmu, validate=False)
    _one_line(e.value, str(fmu), f"modelIdentifier {ident!r} is not a C identifier")
    from cosim.engine.check.model import read_model

    with pytest.raises(FmuUnreadable, match="not a C identifier"):
        read_model(fmu, tmp_path / "x")


@pytest.mark.parametrize("version, needle", [
    ("1.0", "FMI 1.0 is not supported: "), (None, "fmiVersion is missing"), ("4.0", "unknown fmiVersion '4.0'"),
    ("", "unknown fmiVersion ''")])
def test_fmi_versions_that_are_not_supported(tmp_path, version, needle):
    fmu = _fmu(tmp_path / "V.fmu", _md2(version=version))
    with pytest.raises(FmuUnreadable) as e:
        fmi.read_description(fmu)
    _one_line(e.value, needle, str(fmu))


def test_model_exchange_only_and_no_interface(tmp_path):
    me = _fmu(tmp_path / "Me.fmu", _md2(cs=False, me=True))
    with pytest.raises(FmuUnreadable) as e:
        fmi.read_description(me)
    _one_line(e.value, "ModelExchange only: co-simulation is required", str(me))
    none = _fmu(tmp_path / "None.fmu", _md2(cs=False))
    with pytest.raises(FmuUnreadable, match="no <CoSimulation> element"):
        fmi.read_description(none)
    ok = _fmu(tmp_path / "Ok.fmu", _md2())
    assert fmi.read_description(ok, validate=False).coSimulation.modelIdentifier == "Toy"


def test_files_that_are_no_fmu_give_one_line_naming_them(tmp_path):
    d = tmp_path / "Dir.fmu"
    d.mkdir()
    empty = tmp_path / "Empty.fmu"
    empty.write_bytes(b"")
    text = tmp_path / "Text.fmu"
    text.write_text("not a zip")
    cases = [(d, "is a directory"), (empty, "is empty (0 bytes)"), (text, "not a zip archive"),
             (tmp_path / "Missing.fmu", "no such file")]
    if Path("/dev/zero").exists():
        cases.append((Path("/dev/zero"), "is not a regular file"))
    for path, needle in cases:
        for f in (fmi.read_description, lambda p: fmi.extract(p, tmp_path)):
            with pytest.raises(FmuUnreadable) as e:
                f(path)
            _one_line(e.value, str(path), needle)


@pytest.mark.skipif(not hasattr(os, "mkfifo"), reason="POSIX FIFOs")
def test_a_fifo_is_refused_without_opening_it(tmp_path):
    """In a child with a timeout: opening a FIFO with no writer would block forever."""
    fifo = tmp_path / "Pipe.fmu"
    os.mkfifo(fifo)
    code = ("import sys\nfrom cosim.engine import fmi\n"
            "try:\n    fmi.read_description(sys.argv[1])\nexcept fmi.FmuUnreadable as e:\n    print(e)\n")
    p = subprocess.run([sys.executable, "-c", code, str(fifo)], capture_output=True, text=True, timeout=60)
    assert p.returncode == 0, p.stderr
    assert p.stdout.strip() == f"{fifo}: is not a regular file (a FIFO, device or socket), so not an FMU; " \
                               f"give the path of an .fmu archive"


# =========================================================================== raw and checked levels (no FMU)

class _Fake(fmi.BaseInstance):
    """A BaseInstance over Python functions that count their calls."""

    version = "2.0"

    def __init__(self, statuses: dict[str, int]):
        super().__init__("fake", LogSink())
        self.calls: list[str] = []

        def make(name):
            def f(handle, *args):
                self.calls.append(name)
                return statuses[name]
            return f

        self.functions = {n: make(n) for n in statuses}


def test_nothing_is_called_after_fatal():
    inst = _Fake({"fmi2DoStep": 4, "fmi2Terminate": 0, "fmi2GetReal": 0})
    assert inst.call("fmi2DoStep", 0.0, 0.1, 1) == fmi.FATAL and inst.fatal
    for name in ("fmi2Terminate", "fmi2GetReal", "fmi2DoStep"):
        with pytest.raises(AfterFatal, match="nothing was called"):
            inst.call(name)
    with pytest.raises(CosimError) as e:
        inst.checked_call("fmi2Terminate", time=2.5)
    assert e.value.status == fmi.FATAL and e.value.component == "fake" and e.value.time == 2.5
    assert inst.calls == ["fmi2DoStep"]


def test_the_checked_level_raises_above_warning_and_on_a_logged_error():
    inst = _Fake({"fmi2DoStep": 2, "fmi2Terminate": 1, "fmi2Reset": 0})
    assert inst.checked_call("fmi2Terminate") == fmi.WARNING
    with pytest.raises(CosimError) as e:
        inst.checked_call("fmi2DoStep", 1.0, 0.5, 1, time=1.0)
    assert (e.value.component, e.value.call, e.value.time, e.value.status) == ("fake", "fmi2DoStep", 1.0, 2)
    assert "fake: fmi2DoStep returned fmi2Discard at t = 1 s" in str(e.value)
    from cosim.engine.errors import LogMessage

    def logs(handle):
        inst.sink.add("fake", LogMessage(3, "logStatusError", "bad parameter p = -1"))
        return 0

    inst.functions["fmi2Reset"] = logs
    with pytest.raises(CosimError) as e:
        inst.checked_call("fmi2Reset", time=0.0)
    assert e.value.status == fmi.ERROR and "logged an error" in str(e.value) and "bad parameter p = -1" in str(e.value)


def test_fmi2_discard_asks_whether_the_fmu_terminated():
    inst = fmi.Instance2.__new__(fmi.Instance2)  # an Instance2 over Python functions, no library
    fmi.BaseInstance.__init__(inst, "fake2", LogSink())

    def status(handle, kind, flag):
        assert kind == 3  # fmi2Terminated (fmi2StatusKind: DoStep 0, Pending 1, LastSuccessfulTime 2, Terminated 3)
        flag._obj.value = 1
        return 0

    inst.functions = {"fmi2DoStep": lambda h, t, dt, n: 2, "fmi2GetBooleanStatus": status}
    r = inst.do_step(0.5, 0.1)
    assert r == StepResult(fmi.DISCARD, True, False, 0.5)


# =========================================================================== FMI 3.0: the tiny C FMU

@pytest.fixture(scope="module")
def tiny3(tmp_path_factory) -> Path:
    """Fmi3Tiny.fmu built from tests/fmihost (cc -shared -fPIC; fmpy's FMI 3.0 headers)."""
    import fmpy

    out = tmp_path_factory.mktemp("fmi3tiny")
    headers = Path(fmpy.__file__).parent / "c-code"
    obj = out / "tiny3.o"
    subprocess.run(["cc", "-c", "-fPIC", "-O1", "-Wall", "-I", str(headers), str(HERE / "tiny3.c"), "-o", str(obj)],
                   check=True)
    defined = set(re.findall(r"\bT (fmi3\w+)", subprocess.run(["nm", "-g", "--defined-only", str(obj)],
                                                               capture_output=True, text=True, check=True).stdout))
    wanted = {n for n in dir(fmpy.fmi3.FMU3Slave) if n.startswith("fmi3")}
    stubs = out / "stubs3.c"
    stubs.write_text("/* FMI 3.0 functions Fmi3Tiny does not implement: fmi3Error, or NULL */\n" + "".join(
        (f"void *{n}(void) {{ return 0; }}\n" if n.startswith("fmi3Instantiate") else f"int {n}(void) {{ return 3; }}\n")
        for n in sorted(wanted - defined)))
    so = out / "Fmi3Tiny.so"
    subprocess.run(["cc", "-shared", "-fPIC", str(obj), str(stubs), "-o", str(so)], check=True)
    fmu = out / "Fmi3Tiny.fmu"
    with zipfile.ZipFile(fmu, "w", zipfile.ZIP_DEFLATED) as z:
        z.write(HERE / "modelDescription.xml", "modelDescription.xml")
        z.write(so, f"binaries/{fmpy.platform_tuple}/Fmi3Tiny.so")
        z.writestr("resources/readme.txt", "Fmi3Tiny")
    return fmu


def _calls(inst) -> int:
    return ctypes.c_longlong.in_dll(inst.lib.slave.dll, "tiny_calls").value


def _started(fmu: Path, sink: LogSink, name: str = "tiny", **params) -> fmi.Instance3:
    inst = fmi.instantiate(fmu, name, sink)
    assert isinstance(inst, fmi.Instance3) and inst.version == "3.0"
    inst.checked.setup(0.0, 1.0)
    inst.checked.enter_initialization()
    for vr, (kind, value) in params.items():
        getattr(inst.checked, f"set_{kind}")([int(vr[2:])], [value])
    inst.checked.exit_initialization()
    return inst


def test_fmi3_description_and_a_run(tiny3):
    md = fmi.read_description(tiny3)
    assert md.fmiVersion == "3.0" and md.coSimulation.modelIdentifier == "Fmi3Tiny"
    with LogSink() as sink:
        inst = _started(tiny3, sink, vr3=("float64", 2.0), vr2=("float64", 3.0))
        assert [m.message for m in sink.of("tiny")] == ["instantiated"]
        for k in range(10):
            r = inst.checked.do_step(k * 0.1, 0.1)
            assert r.status == fmi.OK and not r.terminate and not r.early_return
            assert r.last_time == pytest.approx((k + 1) * 0.1, abs=1e-15)
        st, (x, t) = inst.get_float64([1, 0])
        assert st == fmi.OK and x == pytest.approx(6.0, rel=1e-12) and t == pytest.approx(1.0, abs=1e-12)
        assert inst.checked.terminate() == fmi.OK
        inst.free()
        assert inst.freed


_LIMITS = [("float32", 10, 1.5), ("int8", 11, -128), ("uint8", 12, 255), ("int16", 13, -32768), ("uint16", 14, 65535),
           ("int32", 15, -2 ** 31), ("uint32", 16, 2 ** 32 - 1), ("int64", 17, -2 ** 63), ("uint64", 18, 2 ** 64 - 1),
           ("boolean", 19, True)]


def test_fmi3_every_type_and_arrays(tiny3):
    with LogSink() as sink:
        inst = _started(tiny3, sink)
        for kind, vr, value in _LIMITS:
            assert getattr(inst, f"set_{kind}")([vr], [value]) == fmi.OK, kind
            st, got = getattr(inst, f"get_{kind}")([vr])
            assert st == fmi.OK and got == [value], (kind, got)
        assert inst.get_float64([20], n_values=3) == (fmi.OK, [1.0, 2.0, 3.0])
        assert inst.set_float64([20, 2], [4.0, 5.0, 6.0, 7.0]) == fmi.OK
        assert inst.get_float64([2, 20], n_values=4) == (fmi.OK, [7.0, 4.0, 5.0, 6.0])
        assert inst.checked.get_int32([4, 15]) == [0, -2 ** 31]
        with pytest.raises(CosimError) as e:
            inst.checked.get_float64([99])
        assert e.value.call == "fmi3GetFloat64" and e.value.status == fmi.ERROR and e.value.component == "tiny"
        assert "no variable of this type has value reference 99" in str(e.value)
        inst.free()


def test_fmi3_state_serialize_and_reset(tiny3):
    with LogSink() as sink:
        inst = _started(tiny3, sink)
        inst.checked.do_step(0.0, 0.25)
        s = inst.checked.get_state()
        blob = inst.checked.serialize(s)
        inst.checked.do_step(0.25, 0.25)
        assert inst.checked.get_float64([1]) == [0.5]
        inst.checked.set_state(s)
        assert inst.checked.get_float64([1]) == [0.25]
        inst.checked.do_step(0.25, 0.5)
        s2 = inst.checked.deserialize(blob)
        inst.checked.set_state(s2)
        assert inst.checked.get_float64([1, 0]) == [0.25, 0.25]
        inst.checked.free_state(s)
        inst.checked.free_state(s2)
        assert inst.checked.reset() == fmi.OK
        assert inst.checked.get_float64([1, 2, 3]) == [0.0, 1.0, 1.0]
        inst.free()


def test_fmi3_terminate_early_return_and_a_logged_error(tiny3):
    with LogSink() as sink:
        ends = _started(tiny3, sink, "ends", vr4=("int32", 1))
        for k in range(5):
            assert ends.do_step(k * 0.1, 0.1).status == fmi.OK
        r = ends.do_step(0.5, 0.1)
        assert (r.status, r.terminate) == (fmi.DISCARD, True)
        assert sink.of("ends")[-1].message == "the simulation ends at t = 0.5"
        ends.free()

        early = _started(tiny3, sink, "early", vr4=("int32", 3))
        r = early.checked.do_step(0.0, 0.2)
        assert r.early_return and r.last_time == pytest.approx(0.1) and early.time == pytest.approx(0.1)
        early.free()

        logs = _started(tiny3, sink, "logs", vr4=("int32", 4))
        assert logs.do_step(0.0, 0.1).status == fmi.OK  # the raw level: the status only
        with pytest.raises(CosimError) as e:
            logs.checked.do_step(0.1, 0.1)
        assert "returned fmi3OK but logged an error" in str(e.value) and "an error logged with fmi3OK" in str(e.value)
        logs.free()


def test_fmi3_nothing_is_called_after_fatal(tiny3):
    with LogSink() as sink:
        inst = _started(tiny3, sink, "fatal", vr4=("int32", 2))
        with pytest.raises(CosimError) as e:
            inst.checked.do_step(0.0, 0.1)
        assert (e.value.component, e.value.call, e.value.status, e.value.time) == ("fatal", "fmi3DoStep", 4, 0.0)
        assert "fatal on purpose" in str(e.value)
        n = _calls(inst)
        for call in (lambda: inst.terminate(), lambda: inst.get_float64([1]), lambda: inst.do_step(0.1, 0.1),
                     lambda: inst.get_state()):
            with pytest.raises(AfterFatal):
                call()
        inst.free()  # leaks: calls nothing either
        assert _calls(inst) == n and inst.freed


def test_fmi3_instantiate_null_is_a_load_error(tiny3):
    with LogSink() as sink:
        with pytest.raises(fmi.LoadError) as e:
            fmi.instantiate(tiny3, "null", sink)
    assert e.value.call == "fmi3InstantiateCoSimulation" and "returned NULL" in str(e.value)


def test_extracted_fmu_is_private_and_cleaned(tiny3):
    """In a child process: ``cleanup_extracted`` removes every extraction of its process, and in this
    one that would pull the folders from under FMUs other tests of this worker still have loaded."""
    code = """if True:
        import os, sys
        from pathlib import Path
        from cosim.engine import fmi
        tiny3 = sys.argv[1]
        d = Path(fmi.extracted_fmu(tiny3))
        assert (d / "modelDescription.xml").exists() and fmi.extracted_fmu(tiny3) == str(d)
        assert fmi.resource_path(d).endswith(os.sep) and "%" not in str(d)
        fmi.cleanup_extracted()
        assert not d.exists()
    """
    r = subprocess.run([sys.executable, "-c", code, str(tiny3)], capture_output=True, text=True, timeout=120)
    assert r.returncode == 0, r.stderr


@pytest.mark.parametrize("layout, held", [
    ("other platform", "binaries/ holds: darwin64/Fmi3Tiny.dylib, x86_64-windows/Fmi3Tiny.dll"),
    ("empty folder", "its binaries/ folder is empty"),
    ("no folder", "the FMU has no binaries/ folder (a source-only FMU: compile it for this platform)"),
])
def test_a_binary_that_is_not_there_names_what_the_fmu_holds(tiny3, tmp_path, layout, held):
    """The load error of an FMU without this platform's binary says what its binaries/ folder holds,
    so that a missing platform, a missing file and a source-only FMU read differently."""
    fmu = tmp_path / "Fmi3Tiny.fmu"
    with zipfile.ZipFile(tiny3) as zin, zipfile.ZipFile(fmu, "w") as zout:
        for zi in zin.infolist():
            if not zi.filename.startswith("binaries/"):
                zout.writestr(zi, zin.read(zi))
        if layout == "other platform":
            zout.writestr("binaries/darwin64/Fmi3Tiny.dylib", b"\0")
            zout.writestr("binaries/x86_64-windows/Fmi3Tiny.dll", b"\0")
        elif layout == "empty folder":
            zout.writestr("binaries/", b"")
    with LogSink() as sink:
        with pytest.raises(fmi.LoadError) as e:
            fmi.instantiate(fmu, "tiny", sink)
    assert e.value.call == "load" and "cannot load the FMU's binary for this platform" in str(e.value)
    assert str(e.value).endswith(held), str(e.value)
