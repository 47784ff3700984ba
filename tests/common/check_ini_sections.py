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
    # PEA_INI_KEY("sec", ...) and a table's own macros over them, K("sec", "key", ...)
    # (a macro of the file whose #define expands to a PEA_INI_ key; fmi/fmu_variables.c's
    # P("name", ...) are FMI variables, not keys)
    own = re.findall(r'#define ([A-Z_]+)\([^)]*\)\s+PEA_INI_[A-Z_]*KEY\(', text)
    pattern = r'PEA_INI_[A-Z_]*KEY\("([a-z_]+)"'
    if own:
        pattern += r'|\b(?:' + "|".join(own) + r')\("([a-z_]+)", "\w+"'
    for section in re.findall(pattern, text):
        if isinstance(section, str):
            section = (section, "")
        used.setdefault(section[0] or section[1], str(path.relative_to(root)))
missing = {s: p for s, p in used.items() if s not in listed}
for s, p in sorted(missing.items()):
    print(f"[{s}] (keys in {p}) is not in pea_ini_project_sections (common/pea_ini.c)")
print(f"{len(used)} sections in key tables, {len(listed)} listed, {len(missing)} missing")
sys.exit(1 if missing else 0)
