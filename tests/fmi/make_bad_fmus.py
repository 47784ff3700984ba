#!/usr/bin/env python3
"""Bad FMUs made from a good one, one fault each, for fmu_import's tests: fmiVersion
3.0, the output variable renamed, the binary replaced by text, and a file that is no
zip. Usage: make_bad_fmus.py GOOD.fmu OUTDIR"""
import os
import sys
import zipfile


def rewrite(good, out, change):
    with zipfile.ZipFile(good) as src, zipfile.ZipFile(out, "w") as dst:
        for item in src.infolist():
            data = change(item.filename, src.read(item.filename))
            dst.writestr(item, data)


def main():
    good, outdir = sys.argv[1:3]
    xml = "modelDescription.xml"
    rewrite(good, os.path.join(outdir, "version3.fmu"),
            lambda n, d: d.replace(b'fmiVersion="2.0"', b'fmiVersion="3.0"') if n == xml else d)
    rewrite(good, os.path.join(outdir, "no_output.fmu"),
            lambda n, d: d.replace(b'name="position_m"', b'name="pos_m"') if n == xml else d)
    rewrite(good, os.path.join(outdir, "bad_binary.fmu"),
            lambda n, d: b"not an ELF file\n" if n.endswith(".so") else d)
    with open(os.path.join(outdir, "not_a_zip.fmu"), "w") as f:
        f.write("plain text\n")
    return 0


if __name__ == "__main__":
    sys.exit(main())
