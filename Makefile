# libfm - one GNU Makefile for the runtime, the trainer, the tools and the tests.
#
#   make                 build everything into $(BUILD)/
#   make check           build and run every Check suite (tests/test_*.c)
#   make check SANITIZE=1  the same with ASan + UBSan
#   make bench           run the benchmarks (they print the machine they ran on)
#   make eval            the paper's tables on this project (scripts/eval.sh, ~15 min)
#   make install PREFIX=/usr/local   everything: header, libraries, fm.pc, tools, man pages
#   make install-lib PREFIX=/usr/local   the runtime only (fm.h, libfm.a, libfm.so*, fm.pc):
#                        needs a C compiler and make, nothing else (no Check, OSMesa, LAPACK)
#   make uninstall       removes what install put there (same PREFIX/DESTDIR)
#   make V=1             show the commands
#   make WERROR=1        warnings are errors (CI does this)
#   make CROSS=aarch64-linux-gnu-   cross-build the runtime and its tests (static)
#   make FM_NO_SIMD=1    build the runtime with the scalar kernels only
#   make FM_DLIB=0       build the tools without dlib's face detector even when
#                        it is installed (default: 1 when pkg-config finds dlib-1)
#   make FM_MHD=0        build fmsetup without its studio (libmicrohttpd; default:
#                        1 when pkg-config finds libmicrohttpd)
#
# GNU conventions: CC, AR, CFLAGS, CPPFLAGS, LDFLAGS, LDLIBS, DESTDIR, PREFIX,
# BINDIR, LIBDIR, INCLUDEDIR, MANDIR are taken from the command line or the
# environment. The flags the project needs (-std=c99, -ffp-contract=off, the
# warnings, the include paths) are added to the user's, never replaced by them:
# CFLAGS carries only the optimisation and debug choice (default -O2 -g).
#
# Every part is found by wildcard, so adding a file needs no edit here:
#   src/runtime/**.c      -> libfm.a       (C99, libc + libm only, no allocation)
#   src/face/*.c          -> libfmface.a   (face-model file, importers, procedural head)
#   src/trainer/*.c       -> libfmtrain.a  (fitting, regressor training, model writer)
#   tools/io/*.c          -> libfmio.a     (images, video, V4L2, setup directories)
#   tools/render/*.c      -> libfmrender.a (OSMesa rendering)
#   tools/detect/         -> libfmdetect.a (face detector + 68 landmarks: dlib's when
#                            pkg-config finds dlib-1, else a stand-in that says so)
#   tools/NAME/*.c        -> $(BUILD)/bin/NAME
#   tests/test_NAME.c     -> $(BUILD)/tests/test_NAME (one Check suite each)
#   bench/bench_NAME.c    -> $(BUILD)/bench/bench_NAME (run by make bench)

BUILD ?= build
PREFIX ?= /usr/local
BINDIR ?= $(PREFIX)/bin
LIBDIR ?= $(PREFIX)/lib
INCLUDEDIR ?= $(PREFIX)/include
MANDIR ?= $(PREFIX)/share/man
CROSS ?=
# make's built-in CC (cc) and AR (ar) give way to $(CROSS)gcc and $(CROSS)ar;
# a CC or AR the user set wins, except that CROSS= on the command line also
# beats a CC exported by the environment (a cross build must not silently
# build for the host). CC=... on the command line always wins (clang --target).
ifeq ($(origin CC),default)
CC = $(CROSS)gcc
else ifneq ($(CROSS),)
ifneq ($(origin CC),command line)
CC = $(CROSS)gcc
endif
endif
ifeq ($(origin AR),default)
AR = $(CROSS)ar
else ifneq ($(CROSS),)
ifneq ($(origin AR),command line)
AR = $(CROSS)ar
endif
endif
PKG_CONFIG ?= pkg-config
INSTALL ?= install

ifeq ($(V),1)
Q :=
else
Q := @
endif

TARGET_ARCH_NAME := $(shell $(CC) -dumpmachine 2>/dev/null | cut -d- -f1)

# -Wconversion is kept for the runtime, whose integer hot path must not
# truncate silently; the float-heavy trainer and tools build without it
# (double->float narrowing there is deliberate and ubiquitous).
WARN_COMMON = -std=c99 -pedantic -Wall -Wextra -Wshadow -Wstrict-prototypes \
              -Wmissing-prototypes -Wpointer-arith -Wvla
WARN_RT = $(WARN_COMMON) -Wconversion -Wno-sign-conversion
CFLAGS ?= -O2 -g
ifeq ($(WERROR),1)
WARN_COMMON += -Werror
endif
# SANITIZE=1 comes after the user's CFLAGS, so its -O1 wins.
ifeq ($(SANITIZE),1)
SAN_CFLAGS := -O1 -g -fno-omit-frame-pointer -fsanitize=address,undefined -fno-sanitize-recover=undefined
SAN_LDFLAGS := -fsanitize=address,undefined
endif
# FUZZ=1 (set by make fuzz for its own clang build): the same plus libFuzzer's
# coverage instrumentation; the fuzz targets link with -fsanitize=fuzzer.
ifeq ($(FUZZ),1)
SAN_CFLAGS := -O1 -g -fno-omit-frame-pointer -fsanitize=fuzzer-no-link,address,undefined \
              -fno-sanitize-recover=undefined
SAN_LDFLAGS := -fsanitize=address,undefined
endif
# TSAN=1 (set by make check-tsan for its own build): ThreadSanitizer.
ifeq ($(TSAN),1)
SAN_CFLAGS := -O1 -g -fno-omit-frame-pointer -fsanitize=thread
SAN_LDFLAGS := -fsanitize=thread
endif
# What every compile gets after the user's CFLAGS: the user chooses the
# optimisation, never the language or the floating-point contract.
FM_CFLAGS = $(CFLAGS) $(SAN_CFLAGS) -ffp-contract=off

# No -ffast-math anywhere: the SIMD kernels must match the scalar ones bit for
# bit, and the trainer must be reproducible. -ffp-contract=off: no fused
# multiply-add in the scalar spec (GCC's C99 mode already does not contract;
# clang, e.g. CC="clang --target=aarch64-linux-gnu" or the Android NDK,
# contracts a * b + c by default, and the projections would then differ).
# One root per tree: every include outside a file's own folder names its
# layer ("runtime/geometry.h", "trainer/train.h", "io/image.h"; docs/architecture.md).
CPPFLAGS_ALL = -Iinclude -Isrc -Itools
# The runtime sees only the public header's root: its own headers are
# included relative to the including file, and nothing else is reachable.
RT_CFLAGS = -Iinclude $(CPPFLAGS) $(FM_CFLAGS) $(WARN_RT) $(RT_LIBM_FLAGS) $(RT_X86_32_FLAGS)
# A strict C99 libm: GCC turns a sinf and a cosf of the same angle into
# sincosf (a GNU extension, absent from other C libraries); as plain calls
# they stay sinf and cosf (tests/test_model_track.c checks libfm.a's calls
# against a C99 allowlist).
RT_LIBM_FLAGS = -fno-builtin-sin -fno-builtin-cos -fno-builtin-sinf -fno-builtin-cosf
# 32-bit x86 (CROSS=i686-linux-gnu-, CC="gcc -m32"): the spec's floats are
# SSE floats (x87 arithmetic rounds differently, and the SIMD kernels and the
# trainer use SSE); the SIMD kernels need SSE2 anyway.
RT_X86_32 := $(shell echo | $(CC) $(CFLAGS) -dM -E - 2>/dev/null | grep -c ' __i386__ ')
RT_X86_32_FLAGS = $(if $(filter-out 0,$(RT_X86_32)),-msse2 -mfpmath=sse)
ifeq ($(FM_NO_SIMD),1)
RT_CFLAGS += -DFM_NO_SIMD=1
endif
# The trainer and tools too, so that a clang build trains the same models as GCC.
HOST_CFLAGS = $(CPPFLAGS_ALL) -D_POSIX_C_SOURCE=200809L -D_DEFAULT_SOURCE $(CPPFLAGS) $(FM_CFLAGS) $(WARN_COMMON) -pthread
HOST_LDFLAGS = $(CFLAGS) $(SAN_CFLAGS) $(LDFLAGS) -pthread

# --- sources ---------------------------------------------------------------
RT_SRC_ALL := $(wildcard src/runtime/*.c src/runtime/*/*.c)
RT_SRC_X86 := $(wildcard src/runtime/kernels/x86/*.c)
RT_SRC_ARM := $(wildcard src/runtime/kernels/arm/*.c)
RT_SRC := $(filter-out $(RT_SRC_X86) $(RT_SRC_ARM),$(RT_SRC_ALL))
ifneq ($(FM_NO_SIMD),1)
ifneq ($(filter x86_64 i686 i586 i386,$(TARGET_ARCH_NAME)),)
RT_SRC += $(RT_SRC_X86)
endif
# The NEON kernels are AArch64 only: 32-bit ARM (arm-linux-gnueabihf-) builds
# the scalar kernels, since ARMv7 NEON float arithmetic flushes denormals to
# zero (no bit-identical float kernels) and lacks vdivq_f32, and NEON is not
# in the armhf baseline (it would need a run-time probe).
ifeq ($(TARGET_ARCH_NAME),aarch64)
RT_SRC += $(RT_SRC_ARM)
endif
endif
FACE_SRC := $(wildcard src/face/*.c)
TRAIN_SRC := $(wildcard src/trainer/*.c)
IO_SRC := $(wildcard tools/io/*.c)
RENDER_SRC := $(wildcard tools/render/*.c)
TOOL_NAMES := $(notdir $(patsubst %/,%,$(wildcard tools/fm*/)))
TEST_SRC := $(wildcard tests/test_*.c)
# Test scripts (tests/test_NAME.py: the studio's browser test) run like the
# Check suites, through a wrapper $(BUILD)/tests/test_NAME.
PY_TEST_SRC := $(wildcard tests/test_*.py)
TEST_NAMES := $(basename $(notdir $(TEST_SRC))) $(basename $(notdir $(PY_TEST_SRC)))
BENCH_SRC := $(wildcard bench/bench_*.c)
BENCH_NAMES := $(basename $(notdir $(BENCH_SRC)))

obj = $(patsubst %.c,$(BUILD)/obj/%.o,$(1))

LIBFM := $(BUILD)/lib/libfm.a
LIBFACE := $(BUILD)/lib/libfmface.a
LIBTRAIN := $(BUILD)/lib/libfmtrain.a
LIBIO := $(BUILD)/lib/libfmio.a
LIBRENDER := $(BUILD)/lib/libfmrender.a
LIBDETECT := $(BUILD)/lib/libfmdetect.a
FM_VERSION := $(shell sed -n 's/^\#define FM_VERSION_\(MAJOR\|MINOR\|PATCH\) \([0-9]*\)$$/\2/p' include/fm.h | paste -sd. -)
LIBFM_SONAME := libfm.so.$(firstword $(subst ., ,$(FM_VERSION)))
LIBFM_SO := $(BUILD)/lib/libfm.so
LIBFM_SO_REAL := $(BUILD)/lib/libfm.so.$(FM_VERSION)

# --- external packages (tools, trainer and tests only) ---------------------
PKGS = libjpeg libpng libv4l2 osmesa
PKG_CFLAGS := $(shell $(PKG_CONFIG) --cflags $(PKGS) 2>/dev/null)
PKG_LIBS := $(shell $(PKG_CONFIG) --libs $(PKGS) 2>/dev/null)
CHECK_CFLAGS := $(shell $(PKG_CONFIG) --cflags check 2>/dev/null)
CHECK_LIBS := $(shell $(PKG_CONFIG) --libs check 2>/dev/null)
LAPACK_LIBS = -llapack -lblas
# The face detector of the offline tools (tools/detect/detect.h): dlib, a C++
# library, behind a C interface, only when it is installed (libdlib-dev; the
# predictor file is libdlib-data's). FM_DLIB=0 leaves it out; without it
# detect_none.c answers every call with FM_E_UNSUPPORTED and the tools fall
# back to hand labels and --init-pts/--init-box.
FM_DLIB ?= $(shell $(PKG_CONFIG) --exists dlib-1 2>/dev/null && echo 1 || echo 0)
ifeq ($(FM_DLIB),1)
DETECT_SRC := tools/detect/detect_dlib.cpp
DLIB_CFLAGS := $(shell $(PKG_CONFIG) --cflags dlib-1 2>/dev/null)
DLIB_LIBS := -Wl,--as-needed $(shell $(PKG_CONFIG) --libs dlib-1 2>/dev/null) -lstdc++ -Wl,--no-as-needed
else
DETECT_SRC := tools/detect/detect_none.c
DLIB_LIBS :=
endif
# The studio of fmsetup (tools/fmsetup/studio.c, docs/setup-studio.md): GNU
# libmicrohttpd, only when pkg-config finds it (Debian libmicrohttpd-dev).
# FM_MHD=0 leaves it out; `fmsetup studio` then says so (exit status 4) and
# the other commands work as before.
FM_MHD ?= $(shell $(PKG_CONFIG) --exists libmicrohttpd 2>/dev/null && echo 1 || echo 0)
ifeq ($(FM_MHD),1)
MHD_CFLAGS := -DFM_HAVE_MHD=1 $(shell $(PKG_CONFIG) --cflags libmicrohttpd 2>/dev/null)
MHD_LIBS := $(shell $(PKG_CONFIG) --libs libmicrohttpd 2>/dev/null)
endif
CXX_WARN = -Wall -Wextra $(if $(filter 1,$(WERROR)),-Werror)
# A link group, so the offline libraries may call each other in any order.
HOST_LIBS = -Wl,--start-group $(LIBRENDER) $(LIBIO) $(LIBDETECT) $(LIBTRAIN) $(LIBFACE) $(LIBFM) -Wl,--end-group \
            $(PKG_LIBS) $(DLIB_LIBS) $(LAPACK_LIBS) -lpthread -lm $(SAN_LDFLAGS)

TOOLS := $(addprefix $(BUILD)/bin/,$(TOOL_NAMES))
TESTS := $(addprefix $(BUILD)/tests/,$(TEST_NAMES))
BENCHES := $(addprefix $(BUILD)/bench/,$(BENCH_NAMES))

.PHONY: all lib check bench eval install install-lib uninstall clean demo check-cross check-cross-aarch64 FORCE
.PHONY: check-fuzz fuzz check-tsan check-layers
.SECONDARY:

ifneq ($(CROSS),)
# Cross builds make the runtime and the runtime's own tests (test_rt_*.c),
# statically linked, e.g. to run NEON kernels under qemu-aarch64-static.
RT_TEST_NAMES := $(basename $(notdir $(wildcard tests/test_rt_*.c)))
# Check for the target comes from Debian multiarch (apt-get install check:arm64):
# its header is in /usr/include (searched after the cross sysroot's own
# headers), its static libraries in /usr/lib/<triple>.
CROSS_TRIPLE := $(patsubst %-,%,$(CROSS))
# Debian's multiarch directory of the triple (i686-linux-gnu: i386-linux-gnu)
CROSS_MULTIARCH := $(patsubst i686-%,i386-%,$(CROSS_TRIPLE))
CROSS_CHECK_CFLAGS ?= -idirafter /usr/include
CROSS_CHECK_LIBS ?= /usr/lib/$(CROSS_MULTIARCH)/libcheck.a /usr/lib/$(CROSS_MULTIARCH)/libsubunit.a -lrt
all: $(LIBFM) $(addprefix $(BUILD)/tests/,$(RT_TEST_NAMES))
$(BUILD)/tests/test_rt_%: tests/test_rt_%.c $(LIBFM)
	@mkdir -p $(dir $@)
	@echo "  CCLD    $@"
	$(Q)$(CC) -Iinclude -Isrc -D_POSIX_C_SOURCE=200809L -D_DEFAULT_SOURCE $(CROSS_CHECK_CFLAGS) $(CPPFLAGS) \
	    $(FM_CFLAGS) $(WARN_COMMON) $(LDFLAGS) -static -o $@ $< $(LIBFM) $(CROSS_CHECK_LIBS) $(LDLIBS) -lm -lpthread
# Run the cross-built runtime suites under qemu user emulation:
#   make CROSS=aarch64-linux-gnu- BUILD=build-arm check-cross-aarch64
#   make CROSS=arm-linux-gnueabihf- BUILD=build-armhf check-cross   (check:armhf)
#   make CROSS=i686-linux-gnu- BUILD=build-i686 CFLAGS="-O2 -g -march=bonnell" check-cross
#                                                  (check:i386; runs natively)
# check-cross runs qemu-<arch>-static of the compiler's target (aarch64, arm);
# 32-bit x86 binaries run on the x86-64 host itself.
QEMU_USER ?= $(if $(filter i686 i586 i386,$(TARGET_ARCH_NAME)),,qemu-$(TARGET_ARCH_NAME)-static)
check-cross: all
	@failed=0; for t in $(addprefix $(BUILD)/tests/,$(RT_TEST_NAMES)); do \
	    echo "== $$t ($(QEMU_USER))"; \
	    CK_FORK=no $(QEMU_USER) $$t || failed=$$((failed+1)); \
	done; test $$failed -eq 0
check-cross-aarch64:
	@test "$(TARGET_ARCH_NAME)" = aarch64 || { echo "check-cross-aarch64: CROSS=$(CROSS) targets $(TARGET_ARCH_NAME)"; exit 1; }
	@$(MAKE) --no-print-directory check-cross
else
all: $(LIBFM) $(LIBFM_SO_REAL) $(LIBFACE) $(LIBTRAIN) $(LIBIO) $(LIBRENDER) $(LIBDETECT) $(TOOLS) $(TESTS) $(BENCHES)
endif

lib: $(LIBFM) $(LIBFM_SO_REAL)

# --- runtime ---------------------------------------------------------------
$(BUILD)/obj/src/runtime/%.o: src/runtime/%.c
	@mkdir -p $(dir $@)
	@echo "  CC      $<"
	$(Q)$(CC) $(RT_CFLAGS) $(RT_ISA_FLAGS) -MMD -MP -c -o $@ $<

# The shared library's objects: the same sources, position independent.
$(BUILD)/pic/src/runtime/%.o: src/runtime/%.c
	@mkdir -p $(dir $@)
	@echo "  CC      $< (PIC)"
	$(Q)$(CC) $(RT_CFLAGS) $(RT_ISA_FLAGS) -fPIC -MMD -MP -c -o $@ $<

# The call graphs with stack frames that tests/test_stack.c checks against
# FM_STACK_BYTES (GCC 10+: NAME.ci beside each object; nothing else changes).
# The bound is for an optimized build: the test runs when CFLAGS has -O2,
# -O3 or -Os and the build is not sanitized (ASan frames are larger).
RT_STACK_FLAGS := $(if $(shell $(CC) -Q --help=common 2>/dev/null | grep -e -fcallgraph-info),-fcallgraph-info=su)
FM_STACK_CI := $(if $(and $(RT_STACK_FLAGS),$(filter -O2 -O3 -Os,$(CFLAGS)),$(if $(SANITIZE),,1)),1,0)
$(BUILD)/obj/src/runtime/%.o: RT_CFLAGS += $(RT_STACK_FLAGS)

# Per-file ISA flags: only the kernel files get them, and the dispatcher
# decides at run time whether they may be called.
$(BUILD)/obj/src/runtime/kernels/x86/%_sse2.o $(BUILD)/pic/src/runtime/kernels/x86/%_sse2.o: RT_ISA_FLAGS = -msse2
$(BUILD)/obj/src/runtime/kernels/x86/%_ssse3.o $(BUILD)/pic/src/runtime/kernels/x86/%_ssse3.o: RT_ISA_FLAGS = -mssse3
$(BUILD)/obj/src/runtime/kernels/x86/%_sse41.o $(BUILD)/pic/src/runtime/kernels/x86/%_sse41.o: RT_ISA_FLAGS = -msse4.1
$(BUILD)/obj/src/runtime/kernels/x86/%_avx2.o $(BUILD)/pic/src/runtime/kernels/x86/%_avx2.o: RT_ISA_FLAGS = -mavx2

$(LIBFM): $(call obj,$(RT_SRC))
	@mkdir -p $(dir $@)
	@echo "  AR      $@"
	$(Q)rm -f $@ && $(AR) rcs $@ $^

# libfm.so.MAJOR.MINOR.PATCH with the soname libfm.so.MAJOR (the major
# version changes when the ABI does), and libfm.so for -lfm. The version
# script exports fm_[a-z]* (the API of fm.h) and keeps the runtime's internal
# fm__* symbols local; -z defs: the library needs nothing but libc and libm.
$(LIBFM_SO_REAL): $(patsubst %.c,$(BUILD)/pic/%.o,$(RT_SRC)) src/runtime/libfm.map
	@mkdir -p $(dir $@)
	@echo "  LD      $@"
	$(Q)$(CC) $(CFLAGS) $(SAN_CFLAGS) -shared -Wl,-soname,$(LIBFM_SONAME) \
	    -Wl,--version-script=src/runtime/libfm.map $(if $(SANITIZE),,-Wl,-z,defs) $(LDFLAGS) \
	    -o $@ $(filter %.o,$^) -lm
	$(Q)ln -sf $(notdir $@) $(BUILD)/lib/$(LIBFM_SONAME)
	$(Q)ln -sf $(LIBFM_SONAME) $(LIBFM_SO)

# --- offline libraries -------------------------------------------------------
$(BUILD)/obj/%.o: %.c
	@mkdir -p $(dir $@)
	@echo "  CC      $<"
	$(Q)$(CC) $(HOST_CFLAGS) $(PKG_CFLAGS) $(CHECK_CFLAGS) -MMD -MP -c -o $@ $<

# The training-time pixel noise vectorizes only without errno after sqrt and
# with branch-free selects; neither flag changes an IEEE result
# (src/trainer/regress_noise.c says why its model is still exact).
$(BUILD)/obj/src/trainer/regress_noise.o: HOST_CFLAGS += -fno-math-errno -fno-trapping-math

$(LIBFACE): $(call obj,$(FACE_SRC))
$(LIBTRAIN): $(call obj,$(TRAIN_SRC))
$(LIBIO): $(call obj,$(IO_SRC))
$(LIBRENDER): $(call obj,$(RENDER_SRC))
$(LIBDETECT): $(patsubst %.cpp,$(BUILD)/obj/%.o,$(call obj,$(DETECT_SRC)))
$(LIBFACE) $(LIBTRAIN) $(LIBIO) $(LIBRENDER) $(LIBDETECT):
	@mkdir -p $(dir $@)
	@echo "  AR      $@"
	$(Q)rm -f $@ && $(AR) rcs $@ $^ $(if $^,,$(BUILD)/obj/empty.o)

$(BUILD)/obj/empty.o:
	@mkdir -p $(dir $@)
	$(Q)echo 'typedef int fm_empty_unit_;' | $(CC) -x c -c -o $@ -

$(LIBFACE) $(LIBTRAIN) $(LIBIO) $(LIBRENDER) $(LIBDETECT): | $(BUILD)/obj/empty.o

# The dlib wrapper: C++14 (dlib's headers need it), the tools' include paths.
$(BUILD)/obj/%.o: %.cpp
	@mkdir -p $(dir $@)
	@echo "  CXX     $<"
	$(Q)$(CXX) $(CPPFLAGS_ALL) -D_DEFAULT_SOURCE $(CPPFLAGS) $(DLIB_CFLAGS) $(CFLAGS) $(SAN_CFLAGS) -std=c++14 \
	    $(CXX_WARN) -pthread -MMD -MP -c -o $@ $<

HOST_LIBDEPS = $(LIBRENDER) $(LIBIO) $(LIBDETECT) $(LIBTRAIN) $(LIBFACE) $(LIBFM)

# --- tools, tests, benchmarks -------------------------------------------------
.SECONDEXPANSION:
$(BUILD)/bin/%: $$(call obj,$$(wildcard tools/%/*.c)) $(HOST_LIBDEPS)
	@mkdir -p $(dir $@)
	@echo "  LD      $@"
	$(Q)$(CC) $(HOST_LDFLAGS) -o $@ $(filter %.o,$^) $(HOST_LIBS) $(LDLIBS)

# The studio's page, tools/fmsetup/studio.html, embedded as one C string
# literal per line (C99 promises literals of 4095 characters only).
$(BUILD)/gen/fmsetup/studio_page.h: tools/fmsetup/studio.html
	@mkdir -p $(dir $@)
	@echo "  GEN     $@"
	$(Q){ echo '/* generated from tools/fmsetup/studio.html by the Makefile */'; \
	    echo 'static const char *const studio_page_lines[] = {'; \
	    sed -e 's/\\/\\\\/g' -e 's/"/\\"/g' -e 's/?/\\?/g' -e 's/^/    "/' -e 's/$$/\\n",/' $<; \
	    echo '};'; } > $@.tmp && mv $@.tmp $@
$(BUILD)/obj/tools/fmsetup/studio.o: $(BUILD)/gen/fmsetup/studio_page.h
$(BUILD)/obj/tools/fmsetup/studio.o: HOST_CFLAGS += -I$(BUILD)/gen $(MHD_CFLAGS)
$(BUILD)/bin/fmsetup: HOST_LIBS += $(MHD_LIBS)

# A test script's wrapper: Debian's /usr/bin/python3 (where python3-selenium
# is) when there is one, else the python3 on PATH; the script skips itself
# with a message when what it needs is missing.
$(addprefix $(BUILD)/tests/,$(basename $(notdir $(PY_TEST_SRC)))): $(BUILD)/tests/%: tests/%.py
	@mkdir -p $(dir $@)
	@echo "  GEN     $@"
	$(Q)printf '#!/bin/sh\n# generated by the Makefile: runs %s\nif [ -x /usr/bin/python3 ]; then py=/usr/bin/python3; else py=python3; fi\nexec "$$py" "%s" "$$@"\n' \
	    '$<' '$(CURDIR)/$<' > $@.tmp && chmod +x $@.tmp && mv $@.tmp $@

$(BUILD)/tests/%: $(BUILD)/obj/tests/%.o $(HOST_LIBDEPS)
	@mkdir -p $(dir $@)
	@echo "  LD      $@"
	$(Q)$(CC) $(HOST_LDFLAGS) -o $@ $< $(HOST_LIBS) $(CHECK_LIBS) $(LDLIBS)

$(BUILD)/bench/%: $(BUILD)/obj/bench/%.o $(HOST_LIBDEPS)
	@mkdir -p $(dir $@)
	@echo "  LD      $@"
	$(Q)$(CC) $(HOST_LDFLAGS) -o $@ $< $(HOST_LIBS) $(LDLIBS)

# Under SANITIZE=1 make check runs SAN_SUITES (CHECK_SUITES=... chooses any):
# the runtime, the model format, the parsers and io, the face-model importers
# and the tools' suites (test_fmtrack trains a small model of its own, but
# drives every input fmtrack reads: 53 s of CPU under ASan; the other 22
# suites and the fuzz replays 22 s, test_io_number (the CSV's number
# formatter, its fixed-size copies) 2.5 s; test_fmsetup_studio sends the studio's
# HTTP server the requests it must refuse). Left out: the suites that fit, train or
# render (test_fit 168 s, test_fit_synth 137, test_train 144, test_verify
# 338, test_background 205, test_procedural 106, test_synth 124, test_render
# 54, test_relight, test_train_tool; test_model_e2e and test_model_jaw time
# out: wall times under ASan on 2 loaded cores): they test numerics on the
# project's own renders rather than untrusted input, and the fuzz replays and
# the io suites cover the input paths they share.
SAN_SUITES = test_rt_core test_rt_kernels test_rt_sample test_rt_track test_model test_model_contour \
             test_model_track test_model_smooth test_io_csv test_io_fuzz test_io_image test_io_number \
             test_io_setup test_io_video test_face test_face_import test_fit_tool test_osc test_fmeval \
             test_fmeval_tools test_lib_shared test_readme test_tools_version test_fmtrack \
             test_fmsetup_studio
ifeq ($(SANITIZE),1)
CHECK_SUITES ?= $(SAN_SUITES)
else
CHECK_SUITES ?= $(TEST_NAMES)
endif

# Tests run from the top of the tree. FM_BUILD points at the build folder (the
# tools are in $FM_BUILD/bin); FM_TMP is a scratch folder of the suite's own,
# emptied per run. CHECK_JOBS suites run at once (default: the CPU count; most
# suites are single-threaded), each into its log, printed in the list's order
# when all are done; a line says when each one ends.
CHECK_JOBS ?= $(shell nproc 2>/dev/null || echo 1)
check: all
	@rm -rf $(BUILD)/tmp && mkdir -p $(BUILD)/tmp/log
	@printf '%s\n' $(CHECK_SUITES) | xargs -P $(CHECK_JOBS) -I @ sh -c ' \
	    mkdir -p $(BUILD)/tmp/@; \
	    FM_BUILD=$(BUILD) FM_TMP=$(BUILD)/tmp/@ FM_STACK_CI=$(FM_STACK_CI) FM_EXTRA_LDFLAGS="$(SAN_LDFLAGS)" \
	        CK_DEFAULT_TIMEOUT=$${CK_DEFAULT_TIMEOUT:-600} $(BUILD)/tests/@ > $(BUILD)/tmp/log/@.log 2>&1; \
	    rc=$$?; echo $$rc > $(BUILD)/tmp/log/@.rc; echo "  done    @ ($$( [ $$rc = 0 ] && echo ok || echo FAILED))"'
	@failed=0; for t in $(CHECK_SUITES); do \
	    echo "== $(BUILD)/tests/$$t"; cat $(BUILD)/tmp/log/$$t.log; \
	    [ "$$(cat $(BUILD)/tmp/log/$$t.rc 2>/dev/null)" = 0 ] || failed=$$((failed+1)); \
	done; \
	if [ $$failed -ne 0 ]; then echo "make check: $$failed suite(s) failed"; exit 1; fi; \
	echo "make check: all $(words $(CHECK_SUITES)) suites passed"

bench: all
	@for b in $(BENCHES); do echo "== $$b"; FM_BUILD=$(BUILD) $$b || exit 1; done

# The whole chain on a procedural user, in a couple of minutes (scripts/demo.sh).
demo: all
	FM_BUILD=$(BUILD) sh scripts/demo.sh

# The evaluation report (docs/results.md): EVAL_OUT=$(BUILD)/eval by default.
eval: $(TOOLS) $(BUILD)/bench/bench_cv_talking
	FM_BUILD=$(BUILD) sh scripts/eval.sh

# install-lib depends on the runtime alone, so that packaging the library
# needs a C compiler and make, not the tools' Check, OSMesa, LAPACK or libjpeg.
# fm.pc's paths are written relative to ${prefix} when they are under PREFIX.
PC_LIBDIR = $(patsubst $(PREFIX)/%,$${prefix}/%,$(LIBDIR))
PC_INCLUDEDIR = $(patsubst $(PREFIX)/%,$${prefix}/%,$(INCLUDEDIR))
install-lib: $(LIBFM) $(LIBFM_SO_REAL)
	$(INSTALL) -d $(DESTDIR)$(INCLUDEDIR) $(DESTDIR)$(LIBDIR)/pkgconfig
	$(INSTALL) -m 644 include/fm.h $(DESTDIR)$(INCLUDEDIR)/fm.h
	$(INSTALL) -m 644 $(LIBFM) $(DESTDIR)$(LIBDIR)/libfm.a
	$(INSTALL) -m 755 $(LIBFM_SO_REAL) $(DESTDIR)$(LIBDIR)/$(notdir $(LIBFM_SO_REAL))
	ln -sf $(notdir $(LIBFM_SO_REAL)) $(DESTDIR)$(LIBDIR)/$(LIBFM_SONAME)
	ln -sf $(LIBFM_SONAME) $(DESTDIR)$(LIBDIR)/libfm.so
	sed -e 's|@PREFIX@|$(PREFIX)|g' -e 's|@LIBDIR@|$(PC_LIBDIR)|g' -e 's|@INCLUDEDIR@|$(PC_INCLUDEDIR)|g' \
	    -e 's|@VERSION@|$(FM_VERSION)|g' fm.pc.in > $(DESTDIR)$(LIBDIR)/pkgconfig/fm.pc

MAN_PAGES := $(wildcard man/*.1)
install: all install-lib
	$(INSTALL) -d $(DESTDIR)$(BINDIR) $(DESTDIR)$(MANDIR)/man1
	$(if $(TOOLS),$(INSTALL) -m 755 $(TOOLS) $(DESTDIR)$(BINDIR)/)
	$(if $(MAN_PAGES),$(INSTALL) -m 644 $(MAN_PAGES) $(DESTDIR)$(MANDIR)/man1/)

# Removes exactly what install and install-lib put under the same
# DESTDIR/PREFIX (and the same BINDIR, LIBDIR, INCLUDEDIR, MANDIR).
uninstall:
	rm -f $(DESTDIR)$(INCLUDEDIR)/fm.h $(DESTDIR)$(LIBDIR)/libfm.a $(DESTDIR)$(LIBDIR)/libfm.so \
	    $(DESTDIR)$(LIBDIR)/$(LIBFM_SONAME) $(DESTDIR)$(LIBDIR)/$(notdir $(LIBFM_SO_REAL)) \
	    $(DESTDIR)$(LIBDIR)/pkgconfig/fm.pc \
	    $(addprefix $(DESTDIR)$(BINDIR)/,$(TOOL_NAMES)) \
	    $(addprefix $(DESTDIR)$(MANDIR)/man1/,$(notdir $(MAN_PAGES)))

# --- fuzz targets (fuzz/README.md) ----------------------------------------
# fuzz/fuzz_NAME.c is one target. It links with fuzz/replay.c into
# $(BUILD)/fuzz/replay_NAME, which make check runs over fixtures/fuzz/NAME/
# (seeds and crash reproducers), and under make fuzz with libFuzzer into
# $(FUZZ_BUILD)/fuzz/fuzz_NAME, built by clang in a folder of its own.
FUZZ_NAMES := $(patsubst fuzz/fuzz_%.c,%,$(wildcard fuzz/fuzz_*.c))
FUZZ_REPLAYS := $(addprefix $(BUILD)/fuzz/replay_,$(FUZZ_NAMES))
FUZZ_COMMON := $(call obj,fuzz/fuzz.c)
# the parsers' libraries only (no trainer, no OSMesa renderer)
FUZZ_LIBDEPS = $(LIBIO) $(LIBFACE) $(LIBFM)
FUZZ_LIBS = -Wl,--start-group $(FUZZ_LIBDEPS) -Wl,--end-group $(PKG_LIBS) -lpthread -lm $(SAN_LDFLAGS)
FUZZ_CC ?= clang
FUZZ_BUILD ?= $(BUILD)-fuzz
FUZZ_SECONDS ?= 60
FUZZ_TARGETS ?= $(FUZZ_NAMES)
# extra libFuzzer options, e.g. FUZZ_OPTS=-jobs=2
FUZZ_OPTS ?=

ifeq ($(CROSS),)
all: $(FUZZ_REPLAYS)
endif

$(BUILD)/fuzz/replay_%: $(call obj,fuzz/fuzz_%.c) $(call obj,fuzz/replay.c) $(FUZZ_COMMON) $(FUZZ_LIBDEPS)
	@mkdir -p $(dir $@)
	@echo "  LD      $@"
	$(Q)$(CC) $(HOST_LDFLAGS) -o $@ $(filter %.o,$^) $(FUZZ_LIBS) $(LDLIBS)

$(BUILD)/fuzz/fuzz_%: $(call obj,fuzz/fuzz_%.c) $(FUZZ_COMMON) $(FUZZ_LIBDEPS)
	@mkdir -p $(dir $@)
	@echo "  LD      $@ (libFuzzer)"
	$(Q)$(CC) $(HOST_LDFLAGS) -fsanitize=fuzzer -o $@ $(filter %.o,$^) $(FUZZ_LIBS) $(LDLIBS)

# Every replay over its corpus (part of make check; ASan under SANITIZE=1).
check-fuzz: $(FUZZ_REPLAYS)
	@failed=0; for t in $(FUZZ_NAMES); do \
	    TMPDIR=$(abspath $(BUILD)) $(BUILD)/fuzz/replay_$$t fixtures/fuzz/$$t || failed=$$((failed+1)); \
	done; test $$failed -eq 0 || { echo "make check-fuzz: $$failed replay(s) failed"; exit 1; }
check: check-fuzz check-layers

# Which layer may include which (docs/architecture.md), on the sources.
check-layers:
	@sh scripts/check-layers.sh

# make fuzz FUZZ_SECONDS=N [FUZZ_TARGETS="model pts"]: each target for N
# seconds with clang -fsanitize=fuzzer,address,undefined, one after another.
# New inputs go to $(FUZZ_BUILD)/corpus/NAME, crashes to
# $(FUZZ_BUILD)/crash/NAME-*: add a reproducer to fixtures/fuzz/NAME/ with
# the fix. A slow input (-timeout, seconds) is a finding too.
fuzz:
	$(MAKE) --no-print-directory BUILD=$(FUZZ_BUILD) CC=$(FUZZ_CC) FUZZ=1 \
	    $(addprefix $(FUZZ_BUILD)/fuzz/fuzz_,$(FUZZ_TARGETS))
	@mkdir -p $(FUZZ_BUILD)/crash
	@failed=0; for t in $(FUZZ_TARGETS); do \
	    mkdir -p $(FUZZ_BUILD)/corpus/$$t; echo "== fuzz_$$t ($(FUZZ_SECONDS) s)"; \
	    TMPDIR=$(abspath $(FUZZ_BUILD)) $(FUZZ_BUILD)/fuzz/fuzz_$$t -max_total_time=$(FUZZ_SECONDS) \
	        -timeout=20 -print_final_stats=1 -artifact_prefix=$(FUZZ_BUILD)/crash/$$t- $(FUZZ_OPTS) \
	        $(FUZZ_BUILD)/corpus/$$t fixtures/fuzz/$$t || failed=$$((failed+1)); \
	done; test $$failed -eq 0 || { echo "make fuzz: $$failed target(s) found a problem"; exit 1; }

# --- threads: make check-tsan -------------------------------------------------
# tests/tsan_trackers.c with a ThreadSanitizer build of libfm (its own folder,
# TSAN_BUILD): two trackers sharing one model in two threads, no race, the
# results of a serial run bit for bit, on the hand model and two tiny trained
# ones (verifier, contour, 8- and 16-bit bins).
TSAN_BUILD ?= $(BUILD)-tsan
TSAN_MODELS = fixtures/runtime/hand-model.bin fixtures/fuzz/model/seed-ict16.bin \
              fixtures/fuzz/model/seed-head8.bin
$(BUILD)/tsan/tsan_trackers: tests/tsan_trackers.c tests/fm_result_eq.h $(LIBFM)
	@mkdir -p $(dir $@)
	@echo "  CCLD    $@"
	$(Q)$(CC) -Iinclude -Isrc $(CPPFLAGS) $(FM_CFLAGS) $(WARN_COMMON) -pthread $(LDFLAGS) \
	    -o $@ $< $(LIBFM) $(SAN_LDFLAGS) $(LDLIBS) -lm
check-tsan:
	$(Q)$(MAKE) --no-print-directory BUILD=$(TSAN_BUILD) TSAN=1 $(TSAN_BUILD)/tsan/tsan_trackers
	TSAN_OPTIONS="halt_on_error=1 exitcode=66" $(TSAN_BUILD)/tsan/tsan_trackers $(TSAN_MODELS)

clean:
	rm -rf $(BUILD)

-include $(shell find $(BUILD)/obj $(BUILD)/pic -name '*.d' 2>/dev/null)
