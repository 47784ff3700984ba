#!/usr/bin/env python3
"""Packs plant_sim's actuator model for one preset as an FMI 2.0 co-simulation FMU.

The binary (build/fmi/pea_plant.so) and the model description come from the build
(fmi/): pea_fmu_describe writes modelDescription.xml with the preset's values as start
values and resources/plant.ini, the configuration the FMU loads; this script zips them
in the FMU layout."""
import argparse
import os
import subprocess
import sys
import tempfile
import zipfile

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))


def actuator_file(arg):
    """A path, or the name of a preset in config/actuators."""
    if os.sep in arg or arg.endswith(".ini"):
        return arg if os.path.isfile(arg) else None
    path = os.path.join(ROOT, "config", "actuators", arg + ".ini")
    return path if os.path.isfile(path) else None


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("actuator", help="an actuator INI file, or a preset name of config/actuators (apa230l)")
    ap.add_argument("out", help="the .fmu to write")
    ap.add_argument("--build", default=os.environ.get("PEA_BUILD_DIR", os.path.join(ROOT, "build")),
                    help="the CMake build directory (default ./build)")
    a = ap.parse_args()
    ini = actuator_file(a.actuator)
    if ini is None:
        presets = sorted(f[:-4] for f in os.listdir(os.path.join(ROOT, "config", "actuators")) if f.endswith(".ini"))
        print(f"fmu: no actuator '{a.actuator}': not a file, and not one of config/actuators/: "
              f"{' '.join(presets)}", file=sys.stderr)
        return 2
    describe = os.path.join(a.build, "fmi", "pea_fmu_describe")
    binary = os.path.join(a.build, "fmi", "pea_plant.so")
    for f in (describe, binary):
        if not os.path.isfile(f):
            print(f"fmu: {f} is missing: build first (./hil setup)", file=sys.stderr)
            return 2
    with tempfile.TemporaryDirectory() as tmp:
        r = subprocess.run([describe, ini, tmp], stderr=subprocess.PIPE, text=True)
        if r.returncode != 0:
            sys.stderr.write(r.stderr.replace("pea_fmu_describe:", "fmu:"))
            return r.returncode
        out_tmp = a.out + ".part"
        with zipfile.ZipFile(out_tmp, "w", zipfile.ZIP_DEFLATED) as z:
            z.write(os.path.join(tmp, "modelDescription.xml"), "modelDescription.xml")
            z.write(os.path.join(tmp, "resources", "plant.ini"), "resources/plant.ini")
            z.write(binary, "binaries/linux64/pea_plant.so")
        os.replace(out_tmp, a.out)
    print(f"fmu: {a.out} (FMI 2.0 co-simulation, {os.path.relpath(ini)})")
    return 0


if __name__ == "__main__":
    sys.exit(main())
