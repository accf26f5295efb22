# dapple - build, test, run. `make run` and `make test` bootstrap through `deps`.
#
#   make deps     check the Debian packages with pkg-config; as root, apt-get install what is missing
#   make all      build build/dappled, the `dapple` client (build/dapple) and the test runner
#   make run      build and start dappled with the built-in default scene
#   make test     build and run every test (SAN=1: with AddressSanitizer + UBSan)
#   make fuzz     libFuzzer targets, FUZZ_SECONDS (60) each; make fuzz-smoke: ~6 s each (tests/fuzz/fuzz.mk)
#   make bench    what accuracy costs in time: ordinary vs prefiltered vs Embree, scaling, server
#                 overhead, into build/bench/ (QUICK=1: a small run; BENCH_ONLY=settings,scale:
#                 rerun those of the stages sweep, settings, scale, server only; never part of `make test`)
#   make clean

# libcrypto (OpenSSL): SHA-256 for scene ids and scene-file checksums (core/util/hash.c).
# OpenImageIO is linked into one module, build/libdapple_oiio.so (core/io/image_oiio.h),
# that core loads when a process first needs an image; no program links it.
PKGS       := OpenImageIO libmicrohttpd libcjson assimp libcrypto
LINK_PKGS  := libmicrohttpd libcjson assimp libcrypto
# libcurl: the `dapple` client's HTTP, and dappled's one client file (server/peer.c, --peer).
CLIENT_PKGS := libcurl
DEB_PKGS   := pkg-config g++ make libopenimageio-dev libmicrohttpd-dev libcjson-dev libassimp-dev curl \
              libcurl4-openssl-dev libssl-dev
CC         ?= gcc
CXX        ?= g++

ifeq ($(SAN),1)
BUILD      := build/san
SANFLAGS   := -fsanitize=address,undefined -fno-omit-frame-pointer -fno-sanitize-recover=undefined
OPT        := -O1
else
BUILD      := build
SANFLAGS   :=
OPT        := -O2
endif

PKG_CFLAGS  = $(shell pkg-config --cflags $(PKGS) 2>/dev/null)
PKG_LIBS    = $(shell pkg-config --libs $(LINK_PKGS) 2>/dev/null)
OIIO_LIBS   = $(shell pkg-config --libs OpenImageIO 2>/dev/null)
# -ffp-contract=off: the watertight intersection relies on a*b - c*d being
# exactly the negation of c*d - a*b; fused multiply-adds would break that.
# No -DNDEBUG, in any build: assert() checks the invariants (job-state counts,
# thread caps, traversal stack depths) wherever the code runs, tests included.
COMMON     := $(OPT) -g -Wall -Wextra -pthread -ffp-contract=off -MMD -MP $(SANFLAGS)
CFLAGS_ALL  = -std=c11 -D_DEFAULT_SOURCE -I. $(COMMON) $(PKG_CFLAGS) $(CFLAGS)
CXXFLAGS_ALL = -std=c++17 -I. $(COMMON) $(PKG_CFLAGS) $(CXXFLAGS)
LDLIBS_ALL  = $(PKG_LIBS) -lstdc++ -lm -ldl -pthread $(SANFLAGS) $(LDLIBS)

CORE_C     := $(wildcard core/*.c core/*/*.c)
CORE_CXX   := $(filter-out core/io/image_oiio.cpp,$(wildcard core/*.cpp core/*/*.cpp))
SERVER_C   := $(wildcard server/*.c server/*/*.c)
API_C      := $(wildcard api/*.c)
TEST_C     := $(wildcard tests/unit/*.c) tests/fuzz/fz_entry.c
CORE_OBJ   := $(CORE_C:%.c=$(BUILD)/%.o) $(CORE_CXX:%.cpp=$(BUILD)/%.o)
# The OpenImageIO module: image_oiio.cpp with its own hidden copy of dp_error.c.
OIIO_MOD   := $(BUILD)/libdapple_oiio.so
OIIO_OBJ   := $(BUILD)/pic/core/io/image_oiio.o $(BUILD)/pic/core/util/dp_error.o
SERVER_OBJ := $(SERVER_C:%.c=$(BUILD)/%.o)
API_OBJ    := $(API_C:%.c=$(BUILD)/%.o)
TEST_OBJ   := $(TEST_C:%.c=$(BUILD)/%.o)

# dapple-compare (behind `dapple compare`) is the one client program that reads
# images (through the OpenImageIO module, as dappled does).
COMPARE_C  := clients/dapple/compare_main.c clients/dapple/cmd_compare.c clients/dapple/cmd_assemble.c \
              clients/dapple/common.c
CLIENT_C   := $(filter-out clients/dapple/compare_main.c clients/dapple/cmd_compare.c clients/dapple/cmd_assemble.c,\
              $(wildcard clients/dapple/*.c))
CLIENT_OBJ := $(CLIENT_C:%.c=$(BUILD)/%.o)
COMPARE_OBJ := $(COMPARE_C:%.c=$(BUILD)/%.o)
CLIENT_CFLAGS = $(shell pkg-config --cflags $(CLIENT_PKGS) 2>/dev/null)
CLIENT_LIBS   = $(shell pkg-config --libs $(CLIENT_PKGS) 2>/dev/null)
WEB_FILES  := $(wildcard clients/web/*.html clients/web/*.css clients/web/*.js)
WEB_OBJ    := $(BUILD)/gen/web_page.o

DAPPLED    := $(BUILD)/dappled
DAPPLE     := $(BUILD)/dapple
DAPPLE_CMP := $(BUILD)/dapple-compare
IMGSTAT    := $(BUILD)/imgstat
TESTBIN    := $(BUILD)/dapple_tests
PORT       ?= 8080
# The recipes that build (run, test, bench, fuzz-build) do it in a sub-make on
# every core, unless the command line gave its own -j.
JOBS       ?= $(shell nproc 2>/dev/null || echo 1)
SUBMAKE     = $(MAKE) --no-print-directory $(if $(filter -j%,$(MAKEFLAGS)),,-j$(JOBS))

.PHONY: all deps test-deps run test bench bench-deps clean

all: $(DAPPLED) $(DAPPLE) $(DAPPLE_CMP) $(TESTBIN) $(IMGSTAT) $(OIIO_MOD)

deps:
	@missing=""; \
	for p in $(PKGS) $(CLIENT_PKGS); do pkg-config --exists $$p 2>/dev/null || missing="$$missing $$p"; done; \
	command -v $(CXX) >/dev/null 2>&1 || missing="$$missing $(CXX)"; \
	if [ -z "$$missing" ]; then echo "deps: all present ($(PKGS) $(CLIENT_PKGS))"; exit 0; fi; \
	echo "deps: missing:$$missing"; \
	if [ "$$(id -u)" = 0 ]; then \
	  export DEBIAN_FRONTEND=noninteractive; \
	  apt-get update -qq && apt-get install -y -qq --no-install-recommends $(DEB_PKGS); \
	else \
	  echo "deps: run as root: apt-get install -y $(DEB_PKGS)"; exit 1; \
	fi

$(BUILD)/libdapple_core.a: $(CORE_OBJ)
	@mkdir -p $(@D)
	ar rcs $@ $^

# Beside the binaries, where core/io/image.c looks for it first.
$(OIIO_MOD): $(OIIO_OBJ)
	$(CXX) -shared -o $@ $^ $(OIIO_LIBS) -lstdc++ -lm -pthread $(SANFLAGS)

$(BUILD)/pic/%.o: %.cpp
	@mkdir -p $(@D)
	$(CXX) $(CXXFLAGS_ALL) -fPIC -fvisibility=hidden -c $< -o $@

$(BUILD)/pic/%.o: %.c
	@mkdir -p $(@D)
	$(CC) $(CFLAGS_ALL) -fPIC -fvisibility=hidden -c $< -o $@

$(DAPPLED): $(SERVER_OBJ) $(API_OBJ) $(WEB_OBJ) $(BUILD)/libdapple_core.a
	$(CC) -o $@ $(SERVER_OBJ) $(API_OBJ) $(WEB_OBJ) $(BUILD)/libdapple_core.a $(CLIENT_LIBS) $(LDLIBS_ALL)

$(BUILD)/server/peer.o: CFLAGS += $(CLIENT_CFLAGS)

# The page of GET / is clients/web/index.html with its stylesheet and script
# inlined, compiled into dappled as the C string api_index_html (api/api.h).
$(BUILD)/gen/web_page.c: $(WEB_FILES) clients/web/embed.sh
	@mkdir -p $(@D)
	sh clients/web/embed.sh clients/web/index.html $@

$(WEB_OBJ): $(BUILD)/gen/web_page.c
	$(CC) $(CFLAGS_ALL) -c $< -o $@

# The `dapple` client: libcurl, cJSON, and core's scene-file reader for `dapple
# scene push` (from libdapple_core.a). --as-needed: none of the server's libraries
# it does not call (libmicrohttpd) is loaded at its start.
$(DAPPLE): $(CLIENT_OBJ) $(BUILD)/libdapple_core.a
	$(CC) -o $@ -Wl,--as-needed $(CLIENT_OBJ) $(BUILD)/libdapple_core.a $(CLIENT_LIBS) $(LDLIBS_ALL)

# dapple-compare: core's image reader (the OpenImageIO module).
$(DAPPLE_CMP): $(COMPARE_OBJ) $(BUILD)/libdapple_core.a
	$(CC) -o $@ $(COMPARE_OBJ) $(BUILD)/libdapple_core.a $(LDLIBS_ALL)

$(BUILD)/clients/%.o: clients/%.c
	@mkdir -p $(@D)
	$(CC) $(CFLAGS_ALL) $(CLIENT_CFLAGS) -c $< -o $@

$(IMGSTAT): $(BUILD)/tests/bench/imgstat.o $(BUILD)/libdapple_core.a
	$(CC) -o $@ $< $(BUILD)/libdapple_core.a $(LDLIBS_ALL)

# Server code that is a pure function of its arguments is unit-tested alone (tests/unit/test_guard.c).
SERVER_UNIT_OBJ := $(BUILD)/server/guard.o $(BUILD)/server/scene_id.o

$(TESTBIN): $(TEST_OBJ) $(API_OBJ) $(SERVER_UNIT_OBJ) $(BUILD)/libdapple_core.a
	$(CC) -o $@ $(TEST_OBJ) $(API_OBJ) $(SERVER_UNIT_OBJ) $(BUILD)/libdapple_core.a $(LDLIBS_ALL)

# The AVX2 path's translation units (core/*/..._avx2.c) are built with -mavx2 on
# x86-64 and run only where the CPU has AVX2 (core/accel/isa.c): one binary, any x86-64.
ISA_AVX2   := $(if $(filter x86_64,$(shell uname -m)),-mavx2)
$(BUILD)/%_avx2.o: ISAFLAGS = $(ISA_AVX2)
# ... and the AVX-512 ones (..._avx512.c) with AVX-512 F and VL, where the CPU has both.
ISA_AVX512 := $(if $(filter x86_64,$(shell uname -m)),-mavx512f -mavx512vl)
$(BUILD)/%_avx512.o: ISAFLAGS = $(ISA_AVX512)

$(BUILD)/%.o: %.c
	@mkdir -p $(@D)
	$(CC) $(CFLAGS_ALL) $(ISAFLAGS) -c $< -o $@

$(BUILD)/%.o: %.cpp
	@mkdir -p $(@D)
	$(CXX) $(CXXFLAGS_ALL) -c $< -o $@

run: deps
	@$(SUBMAKE) $(DAPPLED)
	@echo "starting dappled serve on http://127.0.0.1:$(PORT)/ with the default scene (ready in a few seconds; Ctrl-C stops it)"
	@echo "  page:   http://127.0.0.1:$(PORT)/"
	@echo "  render: curl -o shadow.png 'http://127.0.0.1:$(PORT)/v1/render?scene=default&effect=shadow&output=shaded&width=320&height=240'"
	@echo "  more:   bash clients/curl-examples.sh http://127.0.0.1:$(PORT)   (README.md, section Server)"
	exec $(DAPPLED) serve --listen 127.0.0.1:$(PORT)

# What only `make test` needs, installed as root where missing: valgrind (the memcheck
# server test), util-linux's `script` (the client's progress bar on a pseudo-terminal),
# Chromium, Node.js and npm (the page's browser test), HAProxy and Slurm with munge (the
# farm tests on loopback: farm_haproxy.sh, farm_slurm.sh), then playwright-core from
# tests/browser/package-lock.json into tests/browser/node_modules. Not root, or an install
# that fails: the scripts that need them print SKIP lines, and the summary counts those.
test-deps: deps
	@missing=""; \
	command -v valgrind >/dev/null 2>&1 || missing="$$missing valgrind"; \
	command -v script >/dev/null 2>&1 || missing="$$missing bsdutils"; \
	command -v chromium >/dev/null 2>&1 || missing="$$missing chromium"; \
	command -v node >/dev/null 2>&1 || missing="$$missing nodejs"; \
	command -v npm >/dev/null 2>&1 || missing="$$missing npm"; \
	command -v haproxy >/dev/null 2>&1 || missing="$$missing haproxy"; \
	command -v slurmctld >/dev/null 2>&1 || missing="$$missing slurm-wlm"; \
	command -v munged >/dev/null 2>&1 || missing="$$missing munge"; \
	if [ -n "$$missing" ]; then \
	  if [ "$$(id -u)" = 0 ]; then \
	    export DEBIAN_FRONTEND=noninteractive; \
	    apt-get update -qq && apt-get install -y -qq --no-install-recommends $$missing || \
	      echo "test-deps: apt-get install$$missing failed: the tests that need them report SKIP"; \
	  else \
	    echo "test-deps: missing:$$missing (as root: apt-get install -y$$missing); the tests that need them report SKIP"; \
	  fi; \
	fi; \
	if command -v npm >/dev/null 2>&1 && ! cmp -s tests/browser/package-lock.json tests/browser/node_modules/.dapple-lock; then \
	  (cd tests/browser && npm ci --no-audit --no-fund --loglevel=error && cp package-lock.json node_modules/.dapple-lock) || \
	    echo "test-deps: npm ci in tests/browser failed: the browser test reports SKIP"; \
	fi

test: test-deps
	@$(SUBMAKE) all $(HTTPLOAD)
	HTTPLOAD=$(abspath $(HTTPLOAD)) DAPPLED=$(abspath $(DAPPLED)) DAPPLE=$(abspath $(DAPPLE)) DAPPLE_TESTBIN=$(abspath $(TESTBIN)) bash tests/run_all.sh

# ---- make bench: bench-only packages (gnuplot, Embree 3) and binaries; `make test` never needs them ----
BENCH_C     := bench_main harness split sweep scale latency planner embree_peer report markdown plot planner_report
BENCH_OBJ   := $(BENCH_C:%=$(BUILD)/bench/obj/%.o)
BENCHBIN    := $(BUILD)/dapple_bench
HTTPLOAD    := $(BUILD)/dapple_httpload
# Debian 12's libembree-dev has no embree3.pc, so the header is checked too. Lazy (=):
# only bench recipes expand these.
EMBREE_OK      = $(shell pkg-config --exists embree3 2>/dev/null && echo 1 || { test -f /usr/include/embree3/rtcore.h && echo 1; })
EMBREE_CFLAGS  = $(if $(EMBREE_OK),-DDP_HAVE_EMBREE $(shell pkg-config --cflags embree3 2>/dev/null))
EMBREE_LIBS    = $(if $(EMBREE_OK),$(shell pkg-config --libs embree3 2>/dev/null || echo -lembree3))

bench: deps bench-deps
	@$(SUBMAKE) $(DAPPLED) $(BENCHBIN) $(HTTPLOAD) $(OIIO_MOD)
	DAPPLED=$(abspath $(DAPPLED)) BENCH=$(abspath $(BENCHBIN)) HTTPLOAD=$(abspath $(HTTPLOAD)) \
	  QUICK=$(QUICK) BENCH_ONLY=$(BENCH_ONLY) BENCH_OUT=$(abspath $(BUILD))/bench bash tests/bench/run.sh

bench-deps:
	@missing=""; \
	command -v gnuplot >/dev/null 2>&1 || missing="$$missing gnuplot-nox"; \
	{ pkg-config --exists embree3 2>/dev/null || test -f /usr/include/embree3/rtcore.h; } || missing="$$missing libembree-dev"; \
	if [ -z "$$missing" ]; then echo "bench-deps: gnuplot and Embree 3 present"; exit 0; fi; \
	echo "bench-deps: missing:$$missing"; \
	if [ "$$(id -u)" = 0 ]; then \
	  export DEBIAN_FRONTEND=noninteractive; \
	  apt-get update -qq && apt-get install -y -qq --no-install-recommends $$missing || \
	    echo "bench-deps: install failed; the bench runs without:$$missing"; \
	else \
	  echo "bench-deps: as root: apt-get install -y$$missing; the bench runs without them"; \
	fi

$(BENCHBIN): $(BENCH_OBJ) $(BUILD)/libdapple_core.a
	$(CC) -o $@ $(BENCH_OBJ) $(BUILD)/libdapple_core.a $(EMBREE_LIBS) $(LDLIBS_ALL)

$(HTTPLOAD): $(BUILD)/bench/obj/httpload.o
	$(CC) -o $@ $< -lm -pthread $(SANFLAGS)

# Rebuild embree_peer.o (and relink) when Embree appears or goes: the flags live in a file.
$(BUILD)/bench/embree.flags: FORCE
	@mkdir -p $(@D)
	@echo '$(EMBREE_CFLAGS)' | cmp -s - $@ || echo '$(EMBREE_CFLAGS)' > $@

$(BUILD)/bench/obj/embree_peer.o: $(BUILD)/bench/embree.flags

$(BUILD)/bench/obj/%.o: tests/bench/%.c
	@mkdir -p $(@D)
	$(CC) $(CFLAGS_ALL) $(if $(filter embree_peer,$*),$(EMBREE_CFLAGS)) -c $< -o $@

FORCE:

clean:
	rm -rf build

include tests/fuzz/fuzz.mk

-include $(CORE_OBJ:.o=.d) $(OIIO_OBJ:.o=.d) $(SERVER_OBJ:.o=.d) $(CLIENT_OBJ:.o=.d) $(COMPARE_OBJ:.o=.d) $(WEB_OBJ:.o=.d) $(API_OBJ:.o=.d) $(TEST_OBJ:.o=.d) $(BENCH_OBJ:.o=.d)
