#!/usr/bin/env bash
# Cross-compiles the whole workspace for aarch64 Linux (Jetson Orin/Xavier, Raspberry Pi 4/5 with a
# 64-bit OS) from an x86_64 Debian/Ubuntu machine. Idempotent.
#
#   bash deploy/cross/build-aarch64.sh            # -> target/aarch64-unknown-linux-gnu/release/pixelnav
#
# What it needs and installs when missing: the Rust target (rustup), the GNU cross toolchain and
# the arm64 C library headers (apt; iceoryx2's POSIX layer compiles C and runs bindgen against
# them), libclang for bindgen. On the robot, ONNX Runtime comes from the pinned aarch64 wheel
# (libs/inference/src/runtime.rs) or ORT_DYLIB_PATH (e.g. a JetPack build with CUDA/TensorRT).
set -euo pipefail
cd "$(dirname "$0")/../.."
TARGET=aarch64-unknown-linux-gnu

if ! rustup target list --installed | grep -qx "$TARGET"; then
  rustup target add "$TARGET"
fi
need=()
command -v aarch64-linux-gnu-gcc >/dev/null || need+=(gcc-aarch64-linux-gnu)
[ -f /usr/aarch64-linux-gnu/include/stdio.h ] || need+=(libc6-dev-arm64-cross)
ls /usr/lib/llvm-*/lib/libclang*.so* >/dev/null 2>&1 || ls /usr/lib/*/libclang*.so* >/dev/null 2>&1 || need+=(libclang-dev)
if [ ${#need[@]} -gt 0 ]; then
  sudo=""
  [ "$(id -u)" -ne 0 ] && sudo="sudo"
  $sudo apt-get update -qq
  DEBIAN_FRONTEND=noninteractive $sudo apt-get install -y -qq "${need[@]}"
fi

export CARGO_TARGET_AARCH64_UNKNOWN_LINUX_GNU_LINKER=aarch64-linux-gnu-gcc
export CC_aarch64_unknown_linux_gnu=aarch64-linux-gnu-gcc
export AR_aarch64_unknown_linux_gnu=aarch64-linux-gnu-ar
# bindgen parses the target's headers, not the host's.
export BINDGEN_EXTRA_CLANG_ARGS_aarch64_unknown_linux_gnu="--sysroot=/usr/aarch64-linux-gnu -I/usr/aarch64-linux-gnu/include"

cargo build --release --workspace --target "$TARGET" "$@"
bin="target/$TARGET/release/pixelnav"
file "$bin" 2>/dev/null || true
# The check: the binary is an aarch64 ELF.
arch=$(od -An -t x2 -j 18 -N 2 "$bin" | tr -d ' ')
if [ "$arch" != "00b7" ]; then
  echo "error: $bin is not an aarch64 executable (e_machine 0x$arch)" >&2
  exit 1
fi
echo "built $bin (aarch64)"
