# firmware/Makefile - the host build (host.mk) and the PIC18F452 build (pic.mk).
#   make             the .hex/.cod for the PIC with a size report (pic.mk)
#   make virtual     the simulated arm, build/armsim (host.mk)
#   make test        host unit tests with ASan/UBSan and a bounded fuzz run (host.mk)
#   make sim         gpsim scenarios (pic.mk)
#   make toolchain   the SDCC pic16 port, built once and cached (pic.mk)
#   make release     armfw-<baud>.hex for 115200, 38400, 9600 + SHA256SUMS in build/release/ (pic.mk)
.DEFAULT_GOAL := all
BUILD ?= build

# The git revision goes into VER and STATUS (src/core/config.h): the first 8 hex
# digits of HEAD, or "unknown" outside git (FW_REVISION=... overrides it). The
# stamp file is named after it, so every object that carries it is rebuilt
# when HEAD moves, and only then.
FW_REVISION ?= $(or $(shell git rev-parse HEAD 2>/dev/null | cut -c1-8),unknown)
FW_REVISION_NUM := $(if $(filter unknown,$(FW_REVISION)),0ul,0x$(FW_REVISION)ul)
REV_DEFS  := -DFW_REVISION='"$(FW_REVISION)"' -DFW_REVISION_NUM=$(FW_REVISION_NUM)
REV_STAMP := $(BUILD)/revision-$(FW_REVISION).stamp

$(REV_STAMP):
	@mkdir -p $(BUILD) && rm -f $(BUILD)/revision-*.stamp && touch $@

include host.mk pic.mk
