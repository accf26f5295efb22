# fuzz.mk - libFuzzer targets (included by the Makefile).
#
#   make fuzz         build every target into build/fuzz/ and run each for FUZZ_SECONDS (60)
#   make fuzz-smoke   the same for ~6 s each with a fixed seed (CI)
#   make fuzz-build   only build them
#
# The core, api and fuzz sources are compiled with clang (core/io/image_oiio.cpp
# with clang++, linked in: image.c is built with DP_IMAGE_LINKED, so a texture a
# fuzzed scene names is decoded as dappled decodes it, without the module) into
# build/fuzz/obj, apart from the gcc build in build/. Needs clang and
# libclang-rt-14-dev (libFuzzer, ASan, UBSan runtimes): `make fuzz-deps`
# apt-gets them as root.

FZ_CC        ?= clang
FZ_CXX       ?= clang++
FZ_BUILD     := build/fuzz
FZ_OBJDIR    := $(FZ_BUILD)/obj
FZ_TARGETS   := scene render_request mesh scenefile
FZ_BINS      := $(FZ_TARGETS:%=$(FZ_BUILD)/fuzz_%)
FZ_DEB_PKGS  := clang libclang-rt-14-dev
FUZZ_SECONDS ?= 60
# UB stops the run (a finding), as a memory error does.
FZ_SAN       := -fsanitize=address,undefined -fno-sanitize-recover=undefined -fno-omit-frame-pointer
FZ_COMMON    := -O1 -g -Wall -Wextra -pthread -ffp-contract=off -MMD -MP $(FZ_SAN) -fsanitize=fuzzer-no-link
FZ_CFLAGS     = -std=c11 -D_DEFAULT_SOURCE -I. $(FZ_COMMON) $(PKG_CFLAGS)
FZ_CXXFLAGS   = -std=c++17 -I. $(FZ_COMMON) $(PKG_CFLAGS)
FZ_LIB_SRC   := $(CORE_C) $(CORE_CXX) core/io/image_oiio.cpp $(API_C) tests/fuzz/fz_entry.c
FZ_LIB_OBJ   := $(patsubst %.cpp,$(FZ_OBJDIR)/%.o,$(FZ_LIB_SRC:%.c=$(FZ_OBJDIR)/%.o))

.PHONY: fuzz fuzz-smoke fuzz-build fuzz-deps

fuzz-deps: deps
	@if command -v $(FZ_CC) >/dev/null 2>&1 && echo 'int main(void){return 0;}' | \
	    $(FZ_CC) -x c -fsanitize=fuzzer-no-link,address,undefined -o /dev/null - 2>/dev/null; then \
	  echo "fuzz-deps: $(FZ_CC) with sanitizer runtimes present"; \
	elif [ "$$(id -u)" = 0 ]; then \
	  export DEBIAN_FRONTEND=noninteractive; \
	  apt-get update -qq && apt-get install -y -qq --no-install-recommends $(FZ_DEB_PKGS); \
	else \
	  echo "fuzz-deps: run as root: apt-get install -y $(FZ_DEB_PKGS)"; exit 1; \
	fi

fuzz-build: fuzz-deps
	@$(SUBMAKE) $(FZ_BINS)

fuzz: fuzz-build
	FUZZ_SECONDS=$(FUZZ_SECONDS) bash tests/fuzz/run.sh $(FZ_TARGETS)

fuzz-smoke: fuzz-build
	FUZZ_SECONDS=6 FUZZ_SEED=1 bash tests/fuzz/run.sh $(FZ_TARGETS)

$(FZ_BUILD)/libfz.a: $(FZ_LIB_OBJ)
	@mkdir -p $(@D)
	ar rcs $@ $^

$(FZ_BUILD)/fuzz_%: $(FZ_OBJDIR)/tests/fuzz/fuzz_%.o $(FZ_BUILD)/libfz.a
	$(FZ_CXX) -fsanitize=fuzzer $(FZ_SAN) -o $@ $< $(FZ_BUILD)/libfz.a $(OIIO_LIBS) $(PKG_LIBS) -lm -pthread

$(FZ_OBJDIR)/core/io/image.o: FZ_CFLAGS += -DDP_IMAGE_LINKED

$(FZ_OBJDIR)/%_avx2.o: ISAFLAGS = $(ISA_AVX2)
$(FZ_OBJDIR)/%_avx512.o: ISAFLAGS = $(ISA_AVX512)

$(FZ_OBJDIR)/%.o: %.c
	@mkdir -p $(@D)
	$(FZ_CC) $(FZ_CFLAGS) $(ISAFLAGS) -c $< -o $@

$(FZ_OBJDIR)/%.o: %.cpp
	@mkdir -p $(@D)
	$(FZ_CXX) $(FZ_CXXFLAGS) -c $< -o $@

-include $(FZ_LIB_OBJ:.o=.d) $(FZ_TARGETS:%=$(FZ_OBJDIR)/tests/fuzz/fuzz_%.d)
