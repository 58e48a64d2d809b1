#!/bin/sh
# Generates the C header (header) or the Markdown table (doc) from proto/errors.def on stdin.
mode=$1
sed -n 's/^TP_ERR(\([A-Z0-9_]*\), *\(-\{0,1\}[0-9]*\), *\([0-9]*\), *\(".*"\))$/\1 \2 \3 \4/p' |
awk -v mode="$mode" '
BEGIN {
  if (mode == "header") {
    print "/* generated from proto/errors.def by proto/gen-errors.sh, do not edit */"
    print "#ifndef TP_ERR_GEN_H"; print "#define TP_ERR_GEN_H"
    print "#define TP_ERR_MAP(X) \\"
  } else {
    print "<!-- generated from proto/errors.def by proto/gen-errors.sh, do not edit -->"
    print "# tetrapacs error codes and worker exit statuses"; print ""
    print "Functions return 0 or one of these negative codes; `tetrapacs-worker` exits with the"
    print "status in the third column (0 on success). The server maps a worker exit status back to"
    print "its code with `tp_err_from_exit()`."; print ""
    print "| name | code | exit | meaning |"; print "|---|---|---|---|"
  }
}
{
  name = $1; code = $2; ex = $3; $1 = $2 = $3 = ""; msg = substr($0, 4)
  if (mode == "header") printf "  X(%s, %s, %s, %s) \\\n", name, code, ex, msg
  else { gsub(/"/, "", msg); printf "| TP_E%s | %s | %s | %s |\n", name, code, ex, msg }
}
END { if (mode == "header") { print ""; print "#endif" } }'
