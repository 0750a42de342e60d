#!/usr/bin/env bash
# Builds the worker image without a registry: a stripped release binary,
# the shared libraries it links (from this machine's Debian), a passwd
# entry for the unprivileged user and a writable cache directory, imported
# with podman (or docker) as localhost/entropy-tree-worker:TAG.
#   bash worker/deploy/container/assemble.sh [TAG=0.1]
set -euo pipefail
tag=${1:-0.1}
engine=${ENGINE:-$(command -v podman || command -v docker)}
[ -n "$engine" ] || { echo "error: neither podman nor docker is installed" >&2; exit 1; }
repo=$(cd "$(dirname "$0")/../../.." && pwd)
cd "$repo"
cargo build --release -q -p worker --bin worker
bin=target/release/worker
root=$(mktemp -d); trap 'rm -rf "$root"' EXIT
chmod 0755 "$root"
mkdir -p "$root/usr/local/bin"
strip -o "$root/usr/local/bin/worker" "$bin"
# the dynamic loader and every library the binary needs
for lib in $(ldd "$bin" | grep -o '/[^ ]*'); do
  install -D -m 0755 "$lib" "$root$lib"
done
mkdir -p "$root/etc" "$root/tmp/cache"
chmod 1777 "$root/tmp" "$root/tmp/cache"
echo 'nobody:x:65534:65534:nobody:/nonexistent:/usr/sbin/nologin' > "$root/etc/passwd"
echo 'nogroup:x:65534:' > "$root/etc/group"
tar -C "$root" -c . | "$engine" import \
  --change 'USER 65534:65534' --change 'ENV XDG_CACHE_HOME=/tmp/cache' --change 'ENV NO_COLOR=1' \
  --change 'ENTRYPOINT ["/usr/local/bin/worker"]' - "localhost/entropy-tree-worker:$tag" >/dev/null
echo "localhost/entropy-tree-worker:$tag ($(du -h "$root/usr/local/bin/worker" | cut -f1) stripped binary, $(du -sh "$root" | cut -f1) in all)"
