# Sourced first by natmo's shell scripts (`. "$(dirname "$0")/usage.sh" "$@"`): a first
# argument of -h or --help prints the script's header comment, which is its usage, and
# exits 0 before the script does any work.
case "${1:-}" in
  -h | --help)
    sed -n '2,/^[^#]/{/^#/{s/^# \{0,1\}//;p;}}' "$0"
    exit 0
    ;;
esac
