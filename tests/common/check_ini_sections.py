"""Every section a key table of the project names (PEA_INI_*KEY("section", ...) in
the sources) is in pea_ini_project_sections: otherwise the other nodes refuse the
experiment files that hold it. Usage: check_ini_sections.py SOURCE_DIR"""
import pathlib
import re
import sys

root = pathlib.Path(sys.argv[1])
listed_text = (root / "common" / "pea_ini.c").read_text()
block = listed_text[listed_text.index("pea_ini_project_sections[] = {"):]
listed = set(re.findall(r'"([a-z_]+)"', block[:block.index("NULL}")]))
used = {}
for path in root.rglob("*.c"):
    if path.parts[len(root.parts)] in ("build", "tests", ".venv"):
        continue
    text = path.read_text(errors="replace")
    # PEA_INI_KEY("sec", ...) and a table's own macros, K("sec", "key", ...)
    for section in re.findall(r'PEA_INI_[A-Z_]*KEY\("([a-z_]+)"|\b[A-Z_]+\("([a-z_]+)", "\w+"', text):
        used.setdefault(section[0] or section[1], str(path.relative_to(root)))
missing = {s: p for s, p in used.items() if s not in listed}
for s, p in sorted(missing.items()):
    print(f"[{s}] (keys in {p}) is not in pea_ini_project_sections (common/pea_ini.c)")
print(f"{len(used)} sections in key tables, {len(listed)} listed, {len(missing)} missing")
sys.exit(1 if missing else 0)
