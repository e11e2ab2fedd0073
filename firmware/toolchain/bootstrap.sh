#!/bin/sh
# Build SDCC's pic16 port from Debian's own sdcc source package and install it,
# relocatably, into a cache directory outside the clone.  Idempotent: a no-op
# when the cached toolchain is complete (libsdcc.lib present and a trivial
# pic16 compile works).  See firmware/toolchain/README.md.
#
#   ARM_TOOLCHAIN_DIR  install dir (default: $XDG_CACHE_HOME/armconsole/sdcc-pic16-<ver>)
#   ARM_TOOLCHAIN_WORK build dir   (default: a fresh temp dir, removed on success)
#   JOBS               make -j     (default: number of CPUs)
#
# Prints the install dir as the last line of output.
set -eu

SDCC_VERSION=4.2.0
CACHE_ROOT=${XDG_CACHE_HOME:-$HOME/.cache}/armconsole
DEST=${ARM_TOOLCHAIN_DIR:-$CACHE_ROOT/sdcc-pic16-$SDCC_VERSION}
JOBS=${JOBS:-$(nproc 2>/dev/null || echo 2)}

log() { echo "toolchain: $*" >&2; }

# check DIR: succeeds when DIR holds a working pic16 sdcc
check() {
    d=$1
    [ -x "$d/bin/sdcc" ] || return 1
    [ -f "$d/share/sdcc/lib/pic16/libsdcc.lib" ] || return 1
    t=$(mktemp -d)
    printf 'unsigned char x;\nvoid main(void) { x = 42; }\n' > "$t/t.c"
    ok=0
    ( cd "$t" && "$d/bin/sdcc" -mpic16 -p18f452 -c t.c >/dev/null 2>&1 ) && [ -f "$t/t.o" ] && ok=1
    rm -rf "$t"
    [ $ok = 1 ]
}

if check "$DEST"; then
    log "cached: $DEST"
    echo "$DEST"
    exit 0
fi

for tool in gpasm gplink dpkg-source g++ make bison flex; do
    command -v $tool >/dev/null 2>&1 || { log "missing $tool (see firmware/toolchain/README.md for apt packages)"; exit 1; }
done

if [ -n "${ARM_TOOLCHAIN_WORK:-}" ]; then
    WORK=$ARM_TOOLCHAIN_WORK; KEEP=1; mkdir -p "$WORK"
else
    WORK=$(mktemp -d "${TMPDIR:-/tmp}/sdcc-pic16-build.XXXXXX"); KEEP=0
fi
log "building SDCC $SDCC_VERSION pic16 in $WORK (takes several minutes)"
cd "$WORK"

if [ ! -d src ]; then
    if ! ls sdcc_*.dsc >/dev/null 2>&1; then
        apt-get source --download-only "sdcc=$SDCC_VERSION*" >/dev/null 2>&1 \
            || apt-get source --download-only sdcc >/dev/null \
            || { log "apt-get source sdcc failed: enable deb-src (see README.md)"; exit 1; }
    fi
    dpkg-source -x sdcc_*.dsc src >/dev/null
fi
cd src

# Snag 1: the non-free tree is stripped from Debian's +dfsg source, but
# automake in device/lib/pic16 lists these files as configure dependencies.
# Empty files with an old timestamp keep make from re-running automake.
mkdir -p device/non-free/lib/pic16 device/non-free/include/pic16
for f in supported-devices.ac processors.ac; do
    [ -f device/non-free/lib/pic16/$f ] || : > device/non-free/lib/pic16/$f
    touch -d '2000-01-01 00:00' device/non-free/lib/pic16/$f
done
# The tarball's device/lib/pic16/config.h.in (2010) is older than its
# configure.ac (2022), so make would re-run autoheader (not installed).
# It is up to date in content; mark it so.
touch device/lib/pic16/config.h.in

if [ ! -f config.status ]; then
    ./configure --prefix="$DEST" \
        --disable-mcs51-port --disable-z80-port --disable-z180-port \
        --disable-r2k-port --disable-r2ka-port --disable-r3ka-port \
        --disable-sm83-port --disable-tlcs90-port --disable-ez80_z80-port \
        --disable-z80n-port --disable-ds390-port --disable-ds400-port \
        --disable-pic14-port --disable-hc08-port --disable-s08-port \
        --disable-stm8-port --disable-pdk13-port --disable-pdk14-port \
        --disable-pdk15-port --disable-mos6502-port \
        --disable-ucsim --disable-sdcdb --disable-sdbinutils --disable-non-free \
        > configure.log 2>&1 || { tail -30 configure.log >&2; exit 1; }
fi

# Snag 2: the top Makefile wants sdcc-sdbinutils even when disabled.
make -j"$JOBS" -o sdcc-sdbinutils > make.log 2>&1 || { tail -40 make.log >&2; exit 1; }
# sdcc's Makefile ignores device-library errors: checked below.
[ -f device/lib/pic16/libsdcc/libsdcc.lib ] || [ -f device/lib/build/pic16/libsdcc.lib ] \
    || ls device/lib/pic16/*/libsdcc.lib >/dev/null 2>&1 \
    || { log "device library build failed (no libsdcc.lib)"; grep -n -i 'error' make.log | tail -20 >&2; exit 1; }
make -o sdcc-sdbinutils install > install.log 2>&1 || { tail -40 install.log >&2; exit 1; }

if ! check "$DEST"; then
    log "installed toolchain in $DEST fails the self check"
    exit 1
fi
cd /
[ $KEEP = 1 ] || rm -rf "$WORK"
log "installed: $DEST"
echo "$DEST"
