# firmware/Makefile - the host build (host.mk) and the PIC18F452 build (pic.mk).
#   make             the .hex/.cod for the PIC with a size report (pic.mk)
#   make virtual     the simulated arm, build/armsim (host.mk)
#   make test        host unit tests with ASan/UBSan and a bounded fuzz run (host.mk)
#   make sim         gpsim scenarios (pic.mk)
#   make toolchain   the SDCC pic16 port, built once and cached (pic.mk)
.DEFAULT_GOAL := all

include host.mk pic.mk
