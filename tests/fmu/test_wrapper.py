"""The wrapper build of ``fmu.wrapper`` and its fallback to pythonfmu's stock binary (marker ``fmu``)."""

from __future__ import annotations

import shutil
import zipfile
from pathlib import Path

import pytest

import fmu.wrapper
from fmu.build import FmuWrapperWarning, build_fmus
from fmu.slave_support import STOCK_WINDOWS_REASON, WRAPPER_MARKER, has_squeal_wrapper
from fmu.wrapper import PATCHES, WrapperBuild, _apply, _package_sources, build_wrapper

pytestmark = pytest.mark.fmu


def test_every_change_matches_the_shipped_sources_exactly(tmp_path: Path) -> None:
    for version, package in ((2, "pythonfmu"), (3, "pythonfmu3")):
        shipped = _package_sources(package)
        assert shipped is not None, f"{package} ships no pythonfmu-export sources"
        src = tmp_path / package
        shutil.copytree(shipped, src)
        assert _apply(src, PATCHES[version]) is None
        text = (src / "pythonfmu" / "PySlaveInstance.cpp").read_text(encoding="utf-8")
        assert "*new std::shared_ptr<" in text and "squealMessage" in text
        assert "Py_Finalize();" not in (src / "pythonfmu" / "PyState.hpp").read_text(encoding="utf-8")


def test_a_change_that_does_not_match_is_named(tmp_path: Path) -> None:
    shipped = _package_sources("pythonfmu3")
    assert shipped is not None
    src = tmp_path / "src"
    shutil.copytree(shipped, src)
    source = src / "pythonfmu" / "PySlaveInstance.cpp"
    source.write_text(source.read_text(encoding="utf-8").replace("pyStateMutex{}", "pyStateMutex"), encoding="utf-8")
    problem = _apply(src, PATCHES[3])
    assert problem == "change 'state' matches 0 times in pythonfmu/PySlaveInstance.cpp (expected 1)"


def test_no_compiler_keeps_the_stock_binary(tmp_path: Path) -> None:
    result = build_wrapper(2, tmp_path, compiler="no-such-compiler-g++")
    assert result.library is None and result.reason == "no C++ compiler (no-such-compiler-g++ not on PATH)"


def test_build_warns_and_marks_an_fmu_with_the_stock_wrapper(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setattr(fmu.wrapper, "build_wrapper", lambda version, out: WrapperBuild(None, "no C++ compiler"))
    with pytest.warns(FmuWrapperWarning, match=r"keeps pythonfmu's stock wrapper \(no C\+\+ compiler\)"):
        fmi2, fmi3 = build_fmus(tmp_path)[:2]
    for path, package, platform in ((fmi2, "pythonfmu", "linux64"), (fmi3, "pythonfmu3", "x86_64-linux")):
        with zipfile.ZipFile(path) as z:
            marker = z.read(f"resources/{WRAPPER_MARKER}").decode()
            assert marker == f"linux: stock: no C++ compiler\nwindows: stock: {STOCK_WINDOWS_REASON}\n"
            binary = z.read(f"binaries/{platform}/SquealPinOnDisc.so")
        stock = Path(__import__(package).__file__).parent / "resources" / "binaries" / platform
        assert binary == next(stock.glob("*.so")).read_bytes()


def test_the_marker_names_the_wrapper_of_each_platform(tmp_path: Path) -> None:
    """The Windows DLL is always the stock one: a slave there must never raise into it."""
    (tmp_path / WRAPPER_MARKER).write_text(f"linux: squeal\nwindows: stock: {STOCK_WINDOWS_REASON}\n")
    assert has_squeal_wrapper(str(tmp_path), "linux")
    assert not has_squeal_wrapper(str(tmp_path), "windows")
    assert not has_squeal_wrapper(str(tmp_path), "darwin")
    (tmp_path / WRAPPER_MARKER).write_text("squeal\n")  # the old one-line marker claimed every platform
    assert not has_squeal_wrapper(str(tmp_path), "windows")
