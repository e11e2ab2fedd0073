# PIC18F452 firmware build (SDCC pic16), gpsim scenarios, toolchain bootstrap.
# Included by firmware/Makefile; run as `make -C firmware <target>`.
#   make toolchain   build + cache SDCC's pic16 port (no-op when cached)
#   make all         build/armfw.hex + .cod, size report, fails above 75% flash/RAM
#   make size        the size report only
#   make sim         gpsim scenarios (firmware/sim), "N passed, N failed"
#   make release     build/release/armfw-<baud>.hex for every RELEASE_BAUDS + SHA256SUMS
#                    (+ FLASHING.md); reuses the cached toolchain and build/pic-<baud>/
# Options: BAUD=9600|38400|115200 (default 115200; other rates build into
# build/pic-<BAUD>/), ARM_TOOLCHAIN_DIR=<sdcc install dir>.

SDCC_VERSION      := 4.2.0
ARM_TOOLCHAIN_DIR ?= $(if $(XDG_CACHE_HOME),$(XDG_CACHE_HOME),$(HOME)/.cache)/armconsole/sdcc-pic16-$(SDCC_VERSION)
SDCC              := $(ARM_TOOLCHAIN_DIR)/bin/sdcc
GPASM             ?= gpasm
GPLIB             ?= gplib
GPSIM             ?= gpsim
PYTHON            ?= python3
GPUTILS_INC       ?= $(firstword $(wildcard /usr/share/gputils/header/p18f452.inc /usr/local/share/gputils/header/p18f452.inc))

BAUD     ?= 115200
BUILD    ?= build
PIC_OUT  := $(BUILD)/pic-$(BAUD)
DEV_DIR  := $(BUILD)/dev
PIC_HEX  := $(PIC_OUT)/armfw.hex

PIC_CFLAGS := -mpic16 -p18f452 --no-warn-non-free -Wa,-w2 \
              -I$(DEV_DIR) -Ipic -Isrc/core -DBAUD=$(BAUD) $(REV_DEFS)
PIC_LDFLAGS := --no-crt -Wl,-m -L$(DEV_DIR)

CORE_SRCS := $(sort $(wildcard src/core/*.c))
PIC_CSRCS := pic/crt0.c pic/main.c pic/pwm.c pic/uart.c pic/eeprom.c
PIC_OBJS  := $(patsubst pic/%.c,$(PIC_OUT)/%.o,$(PIC_CSRCS)) $(PIC_OUT)/pwm_isr.o \
             $(patsubst src/core/%.c,$(PIC_OUT)/core_%.o,$(CORE_SRCS))
PIC_HDRS  := $(wildcard pic/*.h src/core/*.h) $(DEV_DIR)/pic18f452.h $(REV_STAMP)

.PHONY: all toolchain size sim release pic-clean
all: $(PIC_HEX)
ifeq ($(BAUD),115200)
all: $(BUILD)/armfw.hex
$(BUILD)/armfw.hex: $(PIC_HEX)
	cp $(PIC_OUT)/armfw.hex $(PIC_OUT)/armfw.cod $(PIC_OUT)/armfw.map $(BUILD)/
endif

toolchain:
	@nice sh toolchain/bootstrap.sh >/dev/null

$(SDCC):
	@nice sh toolchain/bootstrap.sh >/dev/null

# device header + library generated from gputils' p18f452.inc (SDCC's are non-free)
$(DEV_DIR)/pic18f452.h $(DEV_DIR)/pic18f452.c &: toolchain/gen_device.py
	@test -n "$(GPUTILS_INC)" || { echo "p18f452.inc not found: install gputils" >&2; exit 1; }
	@mkdir -p $(DEV_DIR)
	$(PYTHON) toolchain/gen_device.py $(GPUTILS_INC) $(DEV_DIR)

$(DEV_DIR)/libdev18f452.lib: $(DEV_DIR)/pic18f452.c pic/eeprom_gptr.c | $(SDCC)
	nice $(SDCC) $(PIC_CFLAGS) -c $(DEV_DIR)/pic18f452.c -o $(DEV_DIR)/dev.o
	nice $(SDCC) $(PIC_CFLAGS) -c pic/eeprom_gptr.c -o $(DEV_DIR)/eeprom_gptr.o
	rm -f $@ && $(GPLIB) -c $@ $(DEV_DIR)/dev.o $(DEV_DIR)/eeprom_gptr.o

$(PIC_OUT)/%.o: pic/%.c $(PIC_HDRS) | $(SDCC) $(PIC_OUT)/.dir
	nice $(SDCC) $(PIC_CFLAGS) -c $< -o $@

$(PIC_OUT)/core_%.o: src/core/%.c $(PIC_HDRS) | $(SDCC) $(PIC_OUT)/.dir
	nice $(SDCC) $(PIC_CFLAGS) -c $< -o $@

$(PIC_OUT)/pwm_isr.o: pic/pwm_isr.asm | $(PIC_OUT)/.dir
	$(GPASM) -w2 -c $< -o $@

$(PIC_OUT)/.dir:
	@mkdir -p $(PIC_OUT) && touch $@

$(PIC_HEX): $(PIC_OBJS) $(DEV_DIR)/libdev18f452.lib pic/size.py
	@rm -f $@
	nice $(SDCC) $(PIC_CFLAGS) $(PIC_LDFLAGS) -o $@ $(PIC_OBJS) 2>&1 | grep -v 'default linker script' >&2 || true
	@test -f $@ || { echo "link failed" >&2; exit 1; }
	@$(PYTHON) pic/size.py $@ $(PIC_OUT)/armfw.map || { rm -f $@; exit 1; }

size: $(PIC_HEX)
	@$(PYTHON) pic/size.py $(PIC_HEX) $(PIC_OUT)/armfw.map

sim: $(PIC_HEX)
	nice $(PYTHON) sim/run.py --build $(CURDIR)/$(PIC_OUT) --gpsim $(GPSIM) --baud $(BAUD)

# One build per baud rate (each in its own build/pic-<BAUD>/, so they are incremental), all with the same
# FW_REVISION, then the files under release names and their checksums (sha256sum -c SHA256SUMS verifies).
RELEASE_BAUDS ?= 115200 38400 9600
RELEASE_DIR   := $(BUILD)/release

release: | $(SDCC)
	@for b in $(RELEASE_BAUDS); do \
		$(MAKE) --no-print-directory BAUD=$$b FW_REVISION=$(FW_REVISION) $(BUILD)/pic-$$b/armfw.hex || exit 1; \
	done
	@rm -rf $(RELEASE_DIR) && mkdir -p $(RELEASE_DIR)
	@for b in $(RELEASE_BAUDS); do cp $(BUILD)/pic-$$b/armfw.hex $(RELEASE_DIR)/armfw-$$b.hex; done
	@cp FLASHING.md $(RELEASE_DIR)/
	@cd $(RELEASE_DIR) && sha256sum armfw-*.hex > SHA256SUMS
	@if [ -n "$$(git status --porcelain -- . 2>/dev/null)" ]; then \
		echo "release: WARNING: uncommitted changes under firmware/: the files say $(FW_REVISION) but are not that commit" >&2; fi
	@echo "release: firmware $(FW_REVISION) in $(RELEASE_DIR):" && cat $(RELEASE_DIR)/SHA256SUMS

pic-clean:
	rm -rf $(BUILD)/pic-* $(DEV_DIR) $(BUILD)/armfw.*
