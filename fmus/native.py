"""Build the native (C) FMUs: no Python inside.

Each native block is C99 under ``native/``: a plain-C core (``<block>_core.{h,c}``, no FMI)
and a thin adapter ``<ModelIdentifier>.c`` that declares the block (``native/common/block.h``)
to the generic FMI 2.0 co-simulation layer ``native/common/fmi2_block.c``. Its model
description is its Python twin's, with only the model identifier, name, GUID, generation tool
and ``needsExecutionTool`` changed, so the interface (names, value references, units,
descriptions, start values, ranges, dependencies) is identical by construction. The C code
reaches the variables through ``<ModelIdentifier>_description.h``, generated here from that
description (the GUID, one ``VR_<name>`` per variable, the variable table with start values
and ranges): the C code uses names, never numbers.

    timoshenko-cosim build --native            # the Python FMUs and every native FMU
    python -m fmus.native --out build/fmus     # the native FMUs only (--win64 / --no-win64)

Each archive is a source FMU: ``sources/`` holds every .c/.h it is compiled from (flat, with the
generated header: compiling needs no -D defines), listed in ``<SourceFiles>``, beside the
``binaries/linux64`` library compiled here and, where the mingw-w64 cross compiler
(``x86_64-w64-mingw32-gcc``, or $CC_WIN64) is found, the ``binaries/win64`` DLL from the same sources and
flags (``--no-win64``: none; ``--win64``: an error without the compiler). On another platform:
``fmpy compile X.fmu``, or
``cc -std=c99 -O2 -ffp-contract=off -shared -fPIC -I<FMI 2.0 headers> sources/*.c -lm``.

A twin mirrors one version of its Python block: the code digest of the block's FMU
(:func:`fmus.build.block_code_digest`, the ``<digest>`` of its entry module
``<identifier>_<digest>``), recorded in the C source as ``#define MIRRORS_CODE_DIGEST "<digest>"``
in the twin's ``<ModelIdentifier>.c``. The build refuses a Python twin of another version (the C
code would run the old block: port the change, then record the new digest, ``python -m
fmus.native --record-mirrors``), and writes the digest into the FMU's model description as its
``version``, which ``--blocks native`` compares with the Python FMU it stands for
(orchestration/system/block_sets.py).

:data:`NATIVE_BLOCKS` is the one registry of native blocks (model identifier -> Python twin,
source files). Registering a block: one :class:`NativeBlock` entry.
"""

from __future__ import annotations

import hashlib
import os
import re
import shutil
import subprocess
import tempfile
import uuid
import zipfile
from dataclasses import dataclass
from pathlib import Path

from lxml import etree

from .build import DIGEST_LENGTH
# the C build's basics (re-exported: fmus.native.fmi_headers, NativeBuildError, the win64 compiler)
from .c_toolchain import (WIN64_CC, NativeBuildError, add_win64_argument,
                          fmi_headers, win64_compiler, win64_missing)

ROOT = Path(__file__).resolve().parents[1]
NATIVE = ROOT / "native"
#: the generic FMI 2.0 layer every native FMU is built from (under native/), and the repr of
#: floats the cores' messages use
COMMON_SOURCES = ("common/fmi2_block.c", "common/state_format.c", "common/python_repr.c")


@dataclass(frozen=True)
class NativeBlock:
    """A native block: its model identifier, its Python twin's, and its own C sources (under
    native/; the headers beside them and native/common's are found by folder)."""

    model_identifier: str
    python_identifier: str
    sources: tuple[str, ...]

    def source_paths(self) -> list[Path]:
        """Every hand-written .c and .h the FMU is compiled from (the common layer first)."""
        sources = [NATIVE / name for name in (*COMMON_SOURCES, *self.sources)]
        folders = sorted({path.parent for path in sources})
        headers = [header for folder in folders for header in sorted(folder.glob("*.h"))]
        return [*sources, *headers]

    def adapter_source(self) -> Path:
        """The twin's own adapter, ``<ModelIdentifier>.c``: it records the version it mirrors."""
        return NATIVE / next(name for name in self.sources
                             if Path(name).name == f"{self.model_identifier}.c")


#: model identifier -> native block (the plant and the controllers add theirs here)
NATIVE_BLOCKS: dict[str, NativeBlock] = {block.model_identifier: block for block in (
    NativeBlock("FaultyActuatorC", "FaultyActuator",
                ("actuator/actuator_core.c", "actuator/FaultyActuatorC.c")),
    NativeBlock("TimoshenkoArmC", "TimoshenkoArm", ("plant/arm_core.c", "plant/TimoshenkoArmC.c")),
    NativeBlock("AdaptiveFTCC", "AdaptiveFTC",
                ("controller/ftc_core.c", "controller/ftc_block.c", "controller/AdaptiveFTCC.c")),
    NativeBlock("BaselineControllerC", "BaselineController",
                ("controller/ftc_core.c", "controller/ftc_block.c",
                 "controller/BaselineControllerC.c")),
)}

#: how a twin's adapter records the version of its Python block (fmus/build.py's code digest)
_MIRRORS = re.compile(r'^#define MIRRORS_CODE_DIGEST "([0-9a-f]{%d})"$' % DIGEST_LENGTH,
                      re.MULTILINE)

CFLAGS = ["-O2", "-std=c99", "-fPIC", "-shared", "-Wall", "-Wextra", "-Werror",
          "-ffp-contract=off", "-fvisibility=hidden"]
#: what the win64 build adds to CFLAGS: reproducible bytes (ld would write the link time and an
#: image base hashed from the output path into the DLL); -s: no COFF symbol table (a host reads
#: the export table only; 4x smaller)
WIN64_LINK_FLAGS = ["-Wl,--no-insert-timestamp,--disable-auto-image-base", "-s"]
#: the only DLLs a win64 binary may import: Windows' own (the C runtime is msvcrt.dll)
WINDOWS_SYSTEM_DLLS = ("KERNEL32.dll", "msvcrt.dll")
_TYPES = {"Real": "BLOCK_REAL", "Integer": "BLOCK_INTEGER", "Boolean": "BLOCK_BOOLEAN"}
_CAUSALITIES = {"parameter": "BLOCK_PARAMETER", "input": "BLOCK_INPUT", "output": "BLOCK_OUTPUT"}


def native_block(model_identifier: str) -> NativeBlock:
    """The registered block ``model_identifier``; NativeBuildError naming the known ones."""
    try:
        return NATIVE_BLOCKS[model_identifier]
    except KeyError:
        raise NativeBuildError(f"{model_identifier!r} is not a native block; known: "
                               f"{', '.join(NATIVE_BLOCKS)}") from None


def _platform_folder() -> str:
    import platform

    machine = platform.machine().lower()
    system = platform.system()
    if system == "Linux" and machine in ("x86_64", "amd64"):
        return "linux64"
    if system == "Linux" and machine in ("i386", "i686"):
        return "linux32"
    raise NativeBuildError(f"the native build supports Linux only (this is {system} {machine})")


def _python_description(python_identifier: str, python_fmu: Path | None) -> tuple[bytes, str]:
    """(modelDescription.xml, code digest) of the Python twin (built in a temporary folder when
    no FMU is given); NativeBuildError for an FMU that is not a build of this project's block."""
    if python_fmu is not None:
        return _read_python_fmu(python_identifier, python_fmu)
    from .build import build_fmu

    with tempfile.TemporaryDirectory(prefix="timoshenko_native_") as staging:
        return _read_python_fmu(python_identifier, build_fmu(python_identifier, staging))


def _read_python_fmu(python_identifier: str, python_fmu: Path) -> tuple[bytes, str]:
    with zipfile.ZipFile(python_fmu) as archive:
        names = set(archive.namelist())
        entry = (archive.read("resources/slavemodule.txt").decode("utf-8", "replace").strip()
                 if "resources/slavemodule.txt" in names else "")
        xml = archive.read("modelDescription.xml")
    identifier, _, digest = entry.rpartition("_")
    if identifier != python_identifier or not re.fullmatch(r"[0-9a-f]{%d}" % DIGEST_LENGTH, digest):
        raise NativeBuildError(
            f"{python_fmu} is not a build of the block {python_identifier} by timoshenko-cosim "
            f"build (its entry module is {entry or 'missing'!r}, not {python_identifier}_<code "
            "digest>): no twin is known to mirror it")
    return xml, digest


def mirrored_digest(block: NativeBlock) -> str:
    """The code digest of the Python block version the C code of ``block`` mirrors (its
    adapter's ``#define MIRRORS_CODE_DIGEST``); NativeBuildError where it records none."""
    source = block.adapter_source()
    found = _MIRRORS.findall(source.read_text())
    if len(found) != 1:
        raise NativeBuildError(f"{source} must record the version of {block.python_identifier} it "
                               f'mirrors once, as #define MIRRORS_CODE_DIGEST "<{DIGEST_LENGTH} hex '
                               f"digits>\" (found {len(found)})")
    return found[0]


def check_mirrors(block: NativeBlock, digest: str, python_fmu: Path | None = None) -> None:
    """NativeBuildError unless the C code of ``block`` mirrors the Python block of code digest
    ``digest`` (of ``python_fmu``, if given; else of the sources in fmus/)."""
    mirrored = mirrored_digest(block)
    if mirrored != digest:
        what = f"{python_fmu}" if python_fmu is not None else "its sources in fmus/"
        raise NativeBuildError(
            f"{block.model_identifier} mirrors {block.python_identifier} of code digest {mirrored} "
            f"({block.adapter_source()}), but {block.python_identifier} ({what}) is {digest}: the "
            "twin would run the old block. Port the change to its C sources in native/, then "
            f"record the new digest there (python -m fmus.native --record-mirrors)")


def _compiler_version(cc: str) -> str:
    try:
        out = subprocess.run([cc, "--version"], capture_output=True, text=True, check=True).stdout
    except (OSError, subprocess.CalledProcessError) as error:
        raise NativeBuildError(f"C compiler {cc!r} is not usable: {error}") from None
    return out.splitlines()[0].strip() if out else cc


def sources_digest(block: NativeBlock) -> str:
    """SHA-256 over the block's hand-written sources (names and bytes): part of its GUID."""
    digest = hashlib.sha256()
    for path in block.source_paths():
        digest.update(path.name.encode() + b"\0" + path.read_bytes() + b"\0")
    return digest.hexdigest()


def model_description(block: NativeBlock, python_xml: bytes, source_digest: str,
                      compiler: str, mirrored: str) -> tuple[bytes, str]:
    """The C FMU's model description from its Python twin's: (xml bytes, guid); its
    ``version`` is ``mirrored``, the code digest of the Python block version it mirrors."""
    root = etree.fromstring(python_xml)
    root.set("modelName", block.model_identifier)
    root.set("version", mirrored)
    root.set("generationTool", f"timoshenko-cosim fmus/native.py ({compiler})")
    root.set("description", root.get("description", "") + " - native C implementation, no "
             f"Python; version {mirrored}: mirrors {block.python_identifier} of that code digest")
    cosim = root.find("CoSimulation")
    cosim.set("modelIdentifier", block.model_identifier)
    cosim.set("needsExecutionTool", "false")
    _declare_sources(cosim, [*COMMON_SOURCES, *block.sources])
    # reproducible GUID: the description (GUID blanked) and the C sources
    root.set("guid", "")
    digest = hashlib.sha256(etree.tostring(root) + source_digest.encode()).hexdigest()
    guid = "{%s}" % uuid.UUID(digest[:32])
    root.set("guid", guid)
    xml = etree.tostring(root, xml_declaration=True, encoding="UTF-8", pretty_print=True)
    return xml, guid


def _declare_sources(cosim, sources) -> None:
    """<SourceFiles> (the first child of <CoSimulation>): the .c files, flat in sources/."""
    for old in cosim.findall("SourceFiles"):
        cosim.remove(old)
    listing = etree.Element("SourceFiles")
    for source in sources:
        etree.SubElement(listing, "File", name=Path(source).name)
    cosim.insert(0, listing)
    etree.indent(cosim, space="\t", level=1)


# ------------------------------------------------------------------ the generated header
def c_name(variable_name: str) -> str:
    """The C identifier part of a variable: ``effectiveness[1]`` -> ``effectiveness_1``."""
    return re.sub(r"[^0-9A-Za-z_]+", "_", variable_name).strip("_")


def _c_string(text: str) -> str:
    return '"' + text.replace("\\", "\\\\").replace('"', '\\"') + '"'


def _c_double(text: str | None, kind: str) -> str:
    if text is None:
        return "0.0"
    if kind == "Boolean":
        return "1.0" if text.strip().lower() in ("true", "1") else "0.0"
    return repr(float(text))


def _feedthrough(root) -> set[int]:
    """Value references of the outputs that depend on an input (<ModelStructure>)."""
    variables = list(root.find("ModelVariables"))
    inputs = {index for index, v in enumerate(variables, 1) if v.get("causality") == "input"}
    result = set()
    for unknown in root.find("ModelStructure").find("Outputs"):
        dependencies = unknown.get("dependencies")
        depends = (set(map(int, dependencies.split())) if dependencies is not None else inputs)
        if depends & inputs:
            result.add(int(variables[int(unknown.get("index")) - 1].get("valueReference")))
    return result


def description_header(block: NativeBlock, xml: bytes) -> str:
    """``<ModelIdentifier>_description.h``: the GUID, VR_<name> of every variable and the
    variable table (start values, ranges, direct feedthrough) of the model description."""
    root = etree.fromstring(xml)
    feedthrough = _feedthrough(root)
    constants, rows, seen = [], [], {}
    for index, variable in enumerate(root.find("ModelVariables")):
        name, kind = variable.get("name"), variable[0].tag
        vr, causality = int(variable.get("valueReference")), variable.get("causality")
        identifier = "VR_" + c_name(name)
        if vr != index or kind not in _TYPES or causality not in _CAUSALITIES:
            raise NativeBuildError(
                f"{block.python_identifier}: variable {name!r} (value reference {vr}, {kind}, "
                f"{causality}): the native layer takes value references 0, 1, ... in order, "
                "Real/Integer/Boolean, parameter/input/output")
        if identifier in seen:
            raise NativeBuildError(f"{block.python_identifier}: variables {seen[identifier]!r} and "
                                   f"{name!r} have the same C name {identifier}")
        seen[identifier] = name
        typed = variable[0]
        low, high = typed.get("min"), typed.get("max")
        constants.append(f"    {identifier} = {vr},")
        rows.append(f"    {{{_c_string(name)}, {_TYPES[kind]}, {_CAUSALITIES[causality]}, "
                    f"{_c_double(typed.get('start'), kind)}, {int(low is not None)}, "
                    f"{int(high is not None)}, {_c_double(low, kind)}, {_c_double(high, kind)}, "
                    f"{int(vr in feedthrough)}}},")
    guard = f"TIMOSHENKO_{block.model_identifier.upper()}_DESCRIPTION_H"
    return "\n".join([
        f"/* {block.model_identifier}_description.h: generated by fmus/native.py from the model",
        f" * description of {block.python_identifier} (do not edit): its GUID, the value reference",
        " * of every variable by name and the variable table of block.h, in value-reference order */",
        f"#ifndef {guard}", f"#define {guard}", "", '#include "block.h"', "",
        f"#define MODEL_IDENTIFIER {_c_string(block.model_identifier)}",
        f"#define FMU_GUID {_c_string(root.get('guid'))}", "",
        "enum {", *constants, f"    N_VARIABLES = {len(rows)}", "};", "",
        "/* name, type, causality, start, has_min, has_max, min, max, feedthrough */",
        "static const BlockVariable VARIABLES[N_VARIABLES] = {", *rows, "};", "",
        "#endif", ""])


# ------------------------------------------------------------------ building
def stage_sources(block: NativeBlock, xml: bytes, folder: Path) -> list[Path]:
    """The FMU's sources, flat in ``folder``: the hand-written .c/.h and the generated header
    (with the GUID baked in: compiling them needs no -D defines). Returns the .c files."""
    folder.mkdir(parents=True, exist_ok=True)
    for path in block.source_paths():
        if (folder / path.name).exists():
            raise NativeBuildError(f"two sources named {path.name}: the FMU's sources/ is flat")
        shutil.copyfile(path, folder / path.name)
    (folder / f"{block.model_identifier}_description.h").write_text(description_header(block, xml))
    return [folder / path.name for path in block.source_paths() if path.suffix == ".c"]


def compile_sources(sources: list[Path], library: Path, cc: str, extra_flags=()) -> None:
    """gcc -std=c99 ... -shared the sources into ``library`` (NativeBuildError with the output)."""
    command = [cc, *CFLAGS, *extra_flags, f"-I{fmi_headers()}", f"-I{sources[0].parent}",
               "-o", str(library), *map(str, sources), "-lm"]
    completed = subprocess.run(command, capture_output=True, text=True)
    if completed.returncode != 0:
        raise NativeBuildError(f"compiling {library.stem} failed:\n$ {' '.join(command)}\n"
                               f"{completed.stdout}{completed.stderr}")


def build_native(model_identifier: str, out_dir: Path | str = "build/fmus",
                 python_fmu: Path | str | None = None, cc: str | None = None,
                 win64: bool | None = None) -> Path:
    """Compile the native block ``model_identifier`` and package ``<out_dir>/<id>.fmu``.

    python_fmu  its Python twin's .fmu to take the interface from (default: build one)
    cc          the C compiler (default $CC or gcc)
    win64       also binaries/win64/<id>.dll, cross-compiled from the same sources with the same
                flags: None where :func:`win64_compiler` finds the compiler, True (an error
                without it), False (linux only)
    """
    from orchestration.files.atomic import atomic_path

    block = native_block(model_identifier)
    cc = cc or os.environ.get("CC") or "gcc"
    if shutil.which(cc) is None:
        raise NativeBuildError(f"C compiler {cc!r} not found (install gcc, or set CC)")
    win64_cc = win64_compiler() if win64 is not False else None
    if win64 and win64_cc is None:
        raise NativeBuildError(f"the win64 binaries need the mingw-w64 compiler "
                               f"{os.environ.get('CC_WIN64') or WIN64_CC!r}, not found (Debian: "
                               "apt install gcc-mingw-w64-x86-64, or set CC_WIN64)")
    missing = [str(path) for path in block.source_paths() if not path.is_file()]
    if missing or not block.source_paths():
        raise NativeBuildError(f"C sources {', '.join(missing)} are missing (the native build "
                               "needs the source tree: pip install -e .)")
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    platform_folder = _platform_folder()
    python_fmu = Path(python_fmu) if python_fmu else None
    python_xml, digest = _python_description(block.python_identifier, python_fmu)
    check_mirrors(block, digest, python_fmu)
    xml, _ = model_description(block, python_xml, sources_digest(block), _compiler_version(cc),
                               digest)
    with tempfile.TemporaryDirectory(prefix="timoshenko_native_") as staging:
        staging = Path(staging)
        library = staging / f"{block.model_identifier}.so"
        sources = staging / "sources"
        c_files = stage_sources(block, xml, sources)
        compile_sources(c_files, library, cc)
        _check_exports(library)
        dll = staging / f"{block.model_identifier}.dll"
        if win64_cc is not None:
            compile_sources(c_files, dll, win64_cc, WIN64_LINK_FLAGS)
            check_dll(dll)
        fmu = out_dir / f"{block.model_identifier}.fmu"
        # whole or not at all: no torn .fmu, no .partial left by a failed write
        with atomic_path(fmu) as partial, \
                zipfile.ZipFile(partial, "w", zipfile.ZIP_DEFLATED) as archive:
            archive.writestr("modelDescription.xml", xml)
            archive.write(library, f"binaries/{platform_folder}/{block.model_identifier}.so")
            if win64_cc is not None:
                archive.write(dll, f"binaries/win64/{block.model_identifier}.dll")
            for path in sorted(sources.iterdir()):
                archive.write(path, f"sources/{path.name}")
    return fmu


FMI2_FUNCTIONS = (
    "fmi2GetTypesPlatform", "fmi2GetVersion", "fmi2SetDebugLogging", "fmi2Instantiate",
    "fmi2FreeInstance", "fmi2SetupExperiment", "fmi2EnterInitializationMode",
    "fmi2ExitInitializationMode", "fmi2Terminate", "fmi2Reset", "fmi2GetReal", "fmi2GetInteger",
    "fmi2GetBoolean", "fmi2GetString", "fmi2SetReal", "fmi2SetInteger", "fmi2SetBoolean",
    "fmi2SetString", "fmi2GetFMUstate", "fmi2SetFMUstate", "fmi2FreeFMUstate",
    "fmi2SerializedFMUstateSize", "fmi2SerializeFMUstate", "fmi2DeSerializeFMUstate",
    "fmi2GetDirectionalDerivative", "fmi2SetRealInputDerivatives", "fmi2GetRealOutputDerivatives",
    "fmi2DoStep", "fmi2CancelStep", "fmi2GetStatus", "fmi2GetRealStatus", "fmi2GetIntegerStatus",
    "fmi2GetBooleanStatus", "fmi2GetStringStatus")


def _check_exports(library: Path) -> None:
    """Every FMI 2.0 co-simulation function is exported, and nothing links libpython."""
    import ctypes

    handle = ctypes.CDLL(str(library))
    missing = [n for n in FMI2_FUNCTIONS if not hasattr(handle, n)]
    if missing:
        raise NativeBuildError(f"{library.name} does not export {', '.join(missing)}")
    try:
        linked = subprocess.run(["ldd", str(library)], capture_output=True, text=True).stdout
    except OSError:
        return
    if re.search(r"libpython", linked):
        raise NativeBuildError(f"{library.name} links libpython:\n{linked}")


def check_dll(library: Path) -> None:
    """A win64 binary is an x86-64 DLL that exports the FMI 2.0 functions and nothing else, and
    imports only Windows' own DLLs (:data:`WINDOWS_SYSTEM_DLLS`): NativeBuildError otherwise."""
    from .pe_image import PEFormatError, read_pe_image

    try:
        image = read_pe_image(library)
    except PEFormatError as error:
        raise NativeBuildError(str(error)) from None
    if image.machine != "x86-64":
        raise NativeBuildError(f"{library.name} is a {image.machine} image, not x86-64 (win64)")
    missing = [name for name in FMI2_FUNCTIONS if name not in image.exports]
    extra = sorted(set(image.exports) - set(FMI2_FUNCTIONS))
    if missing or extra:
        raise NativeBuildError(f"{library.name} must export the FMI 2.0 functions only; missing: "
                               f"{', '.join(missing) or 'none'}; others: {', '.join(extra) or 'none'}")
    allowed = {name.lower() for name in WINDOWS_SYSTEM_DLLS}
    foreign = [name for name in image.imports if name.lower() not in allowed]
    if foreign:
        raise NativeBuildError(f"{library.name} imports {', '.join(foreign)}: a win64 binary may "
                               f"import only {', '.join(WINDOWS_SYSTEM_DLLS)}")


def main(argv: list[str] | None = None) -> int:
    import argparse

    parser = argparse.ArgumentParser(prog="python -m fmus.native", description=__doc__.splitlines()[0])
    parser.add_argument("blocks", nargs="*", metavar="MODEL_IDENTIFIER",
                        help=f"native blocks to build (default: all, {', '.join(NATIVE_BLOCKS)}; "
                             "with --python-fmu: those whose twins are given)")
    parser.add_argument("--out", type=Path, default=Path("build/fmus"))
    parser.add_argument("--python-fmu", type=Path, action="append", default=[],
                        help="a Python twin's .fmu (<PythonIdentifier>.fmu) to take the interface "
                             "from; repeatable (default: build the twins)")
    parser.add_argument("--mirrors", action="store_true",
                        help="print, per native block, the version of its Python block it mirrors "
                             "(MIRRORS_CODE_DIGEST in its C adapter) and the block's version now "
                             "(the code digest of fmus/); exit 1 where they differ")
    parser.add_argument("--record-mirrors", action="store_true",
                        help="record the Python blocks' versions now as the ones the C code "
                             "mirrors: only after porting their changes to native/ (or checking "
                             "that the C code needs none)")
    add_win64_argument(parser)
    args = parser.parse_args(argv)
    if args.mirrors or args.record_mirrors:
        return _mirrors(args.blocks or list(NATIVE_BLOCKS), record=args.record_mirrors)
    twins = {path.stem: path for path in args.python_fmu}
    names = args.blocks or [name for name, block in NATIVE_BLOCKS.items()
                            if not twins or block.python_identifier in twins]
    if args.win64 is None and win64_compiler() is None:
        print(f"note: {win64_missing()}")
    try:
        for name in names:
            fmu = build_native(name, args.out, twins.get(native_block(name).python_identifier),
                               win64=args.win64)
            print(f"built {fmu}")
    except NativeBuildError as error:
        print(f"error: {error}")
        return 1
    return 0


def _mirrors(names: list[str], record: bool) -> int:
    """--mirrors, --record-mirrors: one line per block; 1 if a block differs (and not recorded)."""
    from .build import block_code_digest

    differs = 0
    for name in names:
        try:
            block = native_block(name)
            mirrored, digest = mirrored_digest(block), block_code_digest(block.python_identifier)
        except NativeBuildError as error:
            print(f"error: {error}")
            return 1
        source = block.adapter_source()
        if record and mirrored != digest:
            text = source.read_text()
            source.write_text(_MIRRORS.sub(f'#define MIRRORS_CODE_DIGEST "{digest}"', text))
            print(f"{name}: recorded {block.python_identifier} {digest} in {source} (was {mirrored})")
        else:
            state = "the same" if mirrored == digest else "DIFFERS"
            differs += mirrored != digest
            print(f"{name}: mirrors {block.python_identifier} {mirrored} ({source}); the block is "
                  f"now {digest}: {state}")
    return 1 if differs else 0


if __name__ == "__main__":
    raise SystemExit(main())
