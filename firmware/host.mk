# host.mk - the host build of the firmware core: the simulated arm, unit tests, fuzzing.
#
#   make -C firmware virtual   build/armsim (the simulated arm on a pty)
#   make -C firmware test      unit tests under ASan/UBSan, then `fuzz`
#   make -C firmware fuzz      libFuzzer on the byte parser for FUZZ_SECONDS (default 20)
#
# The core is compiled with the strictest warnings we can get on the host and
# -funsigned-char, because SDCC pic16 treats char as unsigned.
HOST_CC   ?= cc
FUZZ_CC   ?= clang
HOSTBUILD := $(BUILD)/host
FUZZ_SECONDS ?= 20

CORE_SRC  := $(wildcard src/core/*.c)
CORE_HDR  := $(wildcard src/core/*.h)
CORE_WARN := -std=c99 -pedantic -Wall -Wextra -Werror -Wconversion -Wshadow -funsigned-char
SAN       := -fsanitize=address,undefined -fno-sanitize-recover=all -fno-omit-frame-pointer

.PHONY: virtual test fuzz host-clean

virtual: $(BUILD)/armsim

ARMSIM_SRC := host/armsim.c host/sim_eeprom.c host/servo_model.c host/baud_guard.c

$(BUILD)/armsim: $(ARMSIM_SRC) host/armsim.h $(CORE_SRC) $(CORE_HDR) host.mk $(REV_STAMP)
	@mkdir -p $(BUILD)
	$(HOST_CC) $(CORE_WARN) $(REV_DEFS) -O2 -o $@ $(ARMSIM_SRC) $(CORE_SRC) -lm

TEST_SRC  := host/test_core.c host/test_defences.c host/test_limits.c host/harness.c

$(HOSTBUILD)/test_core: $(TEST_SRC) host/harness.h host/test_util.h $(CORE_SRC) $(CORE_HDR) host.mk $(REV_STAMP)
	@mkdir -p $(HOSTBUILD)
	$(HOST_CC) $(CORE_WARN) $(REV_DEFS) -g -O1 $(SAN) -o $@ $(TEST_SRC) $(CORE_SRC)

$(HOSTBUILD)/fuzz_parser: host/fuzz_parser.c $(CORE_SRC) $(CORE_HDR) host.mk
	@mkdir -p $(HOSTBUILD)
	$(FUZZ_CC) $(CORE_WARN) -g -O1 -fsanitize=fuzzer,address,undefined -fno-sanitize-recover=all \
		-o $@ host/fuzz_parser.c $(CORE_SRC)

# The fuzz run goes first so that the unit test runner's "N passed, N failed"
# is the last line of the output.
test: $(HOSTBUILD)/test_core $(BUILD)/armsim
	$(MAKE) --no-print-directory fuzz
	$(HOSTBUILD)/test_core

# The generated corpus and any crash files stay in build/; only the small seed
# corpus (host/fuzz_seeds) is in git. The full libFuzzer log is in fuzz.log.
fuzz: $(HOSTBUILD)/fuzz_parser
	@mkdir -p $(HOSTBUILD)/fuzz_corpus
	@echo "fuzz: $(FUZZ_SECONDS) s of libFuzzer on the byte parser (log: $(HOSTBUILD)/fuzz.log)"
	@if $(HOSTBUILD)/fuzz_parser -max_total_time=$(FUZZ_SECONDS) -print_final_stats=1 -max_len=512 \
		-artifact_prefix=$(HOSTBUILD)/ $(HOSTBUILD)/fuzz_corpus host/fuzz_seeds \
		> $(HOSTBUILD)/fuzz.log 2>&1; then \
		echo "fuzz: $$(sed -n 's/^stat::number_of_executed_units: *//p' $(HOSTBUILD)/fuzz.log) inputs," \
		     "no crash, no sanitizer report, every pulse within its limits and slew limits"; \
	else tail -40 $(HOSTBUILD)/fuzz.log; echo "fuzz: FAILED (reproducer in $(HOSTBUILD)/)"; exit 1; fi

host-clean:
	rm -rf $(HOSTBUILD) $(BUILD)/armsim
