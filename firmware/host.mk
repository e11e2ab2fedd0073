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
BUILD     ?= build
HOSTBUILD := $(BUILD)/host
FUZZ_SECONDS ?= 20

CORE_SRC  := $(wildcard src/core/*.c)
CORE_HDR  := $(wildcard src/core/*.h)
CORE_WARN := -std=c99 -pedantic -Wall -Wextra -Werror -Wconversion -Wshadow -funsigned-char
SAN       := -fsanitize=address,undefined -fno-sanitize-recover=all -fno-omit-frame-pointer

.PHONY: virtual test fuzz host-clean

virtual: $(BUILD)/armsim

$(BUILD)/armsim: host/armsim.c $(CORE_SRC) $(CORE_HDR) host.mk
	@mkdir -p $(BUILD)
	$(HOST_CC) $(CORE_WARN) -O2 -o $@ host/armsim.c $(CORE_SRC)

$(HOSTBUILD)/test_core: host/test_core.c host/test_util.h $(CORE_SRC) $(CORE_HDR) host.mk
	@mkdir -p $(HOSTBUILD)
	$(HOST_CC) $(CORE_WARN) -g -O1 $(SAN) -o $@ host/test_core.c $(CORE_SRC)

$(HOSTBUILD)/fuzz_parser: host/fuzz_parser.c $(CORE_SRC) $(CORE_HDR) host.mk
	@mkdir -p $(HOSTBUILD)
	$(FUZZ_CC) $(CORE_WARN) -g -O1 -fsanitize=fuzzer,address,undefined -fno-sanitize-recover=all \
		-o $@ host/fuzz_parser.c $(CORE_SRC)

test: $(HOSTBUILD)/test_core $(BUILD)/armsim
	$(HOSTBUILD)/test_core
	$(MAKE) --no-print-directory fuzz

# The generated corpus stays in build/; only the small seed corpus is in git.
fuzz: $(HOSTBUILD)/fuzz_parser
	@mkdir -p $(HOSTBUILD)/fuzz_corpus
	$(HOSTBUILD)/fuzz_parser -max_total_time=$(FUZZ_SECONDS) -print_final_stats=1 \
		-max_len=512 $(HOSTBUILD)/fuzz_corpus host/fuzz_seeds

host-clean:
	rm -rf $(HOSTBUILD) $(BUILD)/armsim
