# tetrapacs: one Makefile builds everything into $(BUILD).
#   make            build tetrapacsd, tetrapacs-worker and the tests' programs
#   make run        install missing packages, build, start the server on the defaults
#   make test       install missing packages, build, run the whole suite (last line: N passed, N failed)
#   make bench      every benchmark (bench-ingest, bench-volume, bench-seg, bench-mesh, bench-service, bench-api)
#   make sanitize   ASan+UBSan build in build-san/ and the suite against it
#   make valgrind   the unit tests under valgrind
#   make fuzz       libFuzzer harnesses (clang), 60 s each; FUZZ_SECONDS=N, FUZZ_TARGETS=dcm|http
#   make deps       deploy/install-deps.sh
#   make docs       regenerate proto/errors.md, then the docs checks (tests/integration/docs_*: the
#                   configuration table, the source map, the README's tour)
# Sources are found by wildcard: server/*.c|cc -> tetrapacsd, worker/*.c|cc and worker/<stage>/*.c|cc
# -> tetrapacs-worker, tests/unit/server_*.c and tests/unit/worker_*.c -> one cmocka program each,
# linked with the module objects of that side (everything but main.o), tests/tools/*.c|cc -> helper
# programs.

BUILD    ?= build
CC       := gcc
CXX      := g++
OPT      ?= -O2
SAN      ?=
# -ffp-contract=off everywhere: the mesher's exact predicates must not be fused into FMAs, and
# the rest of the code gains nothing from contraction that is worth a second set of flags.
COMMON   := $(OPT) -g -Wall -Wextra -Werror -ffp-contract=off -fno-fast-math -MMD -MP -pthread \
            -Iproto -I$(BUILD)/gen $(SAN)
CFLAGS   := -std=c11 -D_GNU_SOURCE $(COMMON)
CXXFLAGS := -std=c++17 -D_GNU_SOURCE $(COMMON) -Wno-deprecated-declarations
LDFLAGS  := -pthread -Wl,--as-needed $(SAN)

DCMTK_LIBS  := -ldcmjpls -ldcmtkcharls -ldcmjpeg -lijg8 -lijg12 -lijg16 -ldcmimage -ldcmimgle \
               -ldcmnet -ldcmtls -ldcmdata -loflog -lofstd
SERVER_LIBS := $(DCMTK_LIBS) -lsqlite3 -lmicrohttpd -lcjson -luv -lz -lcrypto -lm
WORKER_LIBS := $(DCMTK_LIBS) -lopenjp2 -lcjson -lz -lm
TEST_LIBS   := -lcmocka

PROTO_SRC  := $(wildcard proto/*.c)
SERVER_SRC := $(wildcard server/*.c server/*.cc)
# worker/ is grouped by pipeline stage (docs/architecture.md): the commands at the top, one
# directory per stage; its sources and the tests find worker headers through these include paths.
WORKER_DIRS := worker worker/dicom worker/volume worker/seg worker/geom worker/surface worker/mesh worker/io
WORKER_SRC := $(wildcard $(addsuffix /*.c,$(WORKER_DIRS)) $(addsuffix /*.cc,$(WORKER_DIRS)))
obj = $(patsubst %,$(BUILD)/obj/%.o,$(basename $(1)))

PROTO_OBJ      := $(call obj,$(PROTO_SRC))
SERVER_OBJ     := $(call obj,$(SERVER_SRC))
WORKER_OBJ     := $(call obj,$(WORKER_SRC))
SERVER_LIB_OBJ := $(filter-out %/main.o,$(SERVER_OBJ)) $(PROTO_OBJ)
WORKER_LIB_OBJ := $(filter-out %/main.o,$(WORKER_OBJ)) $(PROTO_OBJ)

UNIT_SERVER := $(patsubst tests/unit/%.c,$(BUILD)/tests/%,$(wildcard tests/unit/server_*.c))
UNIT_WORKER := $(patsubst tests/unit/%.c,$(BUILD)/tests/%,$(wildcard tests/unit/worker_*.c))
TOOLS_SRC   := $(wildcard tests/tools/*.c tests/tools/*.cc)
TOOLS       := $(patsubst tests/tools/%,$(BUILD)/tools/%,$(basename $(TOOLS_SRC)))
# LD_PRELOAD fault injectors for the tests: tests/preload/X.c -> $(BUILD)/tools/X.so
PRELOADS    := $(patsubst tests/preload/%.c,$(BUILD)/tools/%.so,$(wildcard tests/preload/*.c))

BINS := $(BUILD)/bin/tetrapacsd $(BUILD)/bin/tetrapacs-worker
# The web viewer (docs/viewer.md): bundled by esbuild from viewer/ into $(BUILD)/viewer, beside
# bin/ (tetrapacsd's default viewer_dir). Part of all only when npm and viewer/node_modules exist
# (deploy/install-deps.sh runs npm ci), so a build without node still builds the C programs.
VIEWER_SRC := $(wildcard viewer/src/*) viewer/build.mjs viewer/package-lock.json
VIEWER     := $(if $(and $(shell command -v npm 2>/dev/null),$(wildcard viewer/node_modules)),$(BUILD)/viewer/index.html)
GEN  := $(BUILD)/gen/tp_err_gen.h

.PHONY: all run test bench bench-ingest bench-volume bench-seg bench-mesh bench-service bench-api sanitize valgrind fuzz \
        deps deps-ok clean docs
all: $(BINS) $(UNIT_SERVER) $(UNIT_WORKER) $(TOOLS) $(PRELOADS) proto/errors.md $(VIEWER)

$(BUILD)/gen/tp_err_gen.h: proto/errors.def proto/gen-errors.sh
	@mkdir -p $(@D)
	sh proto/gen-errors.sh header < $< > $@.tmp && mv $@.tmp $@
proto/errors.md: proto/errors.def proto/gen-errors.sh
	sh proto/gen-errors.sh doc < $< > $@.tmp && mv $@.tmp $@

# Headers are found by name: the worker's sources and the worker_* tests and tools on the worker's
# paths, the server_* tests and tools on server/ (tests/unit/tp_test.h beside the tests). The two
# sides never share one path list: each may hold a header of the same name (clock.h). server/ is
# -iquote, for #include "..." only: its sched.h must not stand in for the system's <sched.h>.
WORKER_SIDE := $(BUILD)/obj/worker/%.o $(BUILD)/obj/tests/unit/worker_%.o $(BUILD)/obj/tests/tools/worker_%.o
SERVER_SIDE := $(BUILD)/obj/tests/unit/server_%.o $(BUILD)/obj/tests/tools/server_%.o
$(WORKER_SIDE): CFLAGS += $(addprefix -I,$(WORKER_DIRS))
$(WORKER_SIDE): CXXFLAGS += $(addprefix -I,$(WORKER_DIRS))
$(SERVER_SIDE): CFLAGS += -iquote server
$(SERVER_SIDE): CXXFLAGS += -iquote server
$(BUILD)/obj/%.o: %.c $(GEN)
	@mkdir -p $(@D)
	$(CC) $(CFLAGS) -c $< -o $@
$(BUILD)/obj/%.o: %.cc $(GEN)
	@mkdir -p $(@D)
	$(CXX) $(CXXFLAGS) -c $< -o $@

# server/schema.c embeds schema.sql with .incbin: rebuild it when the schema changes.
$(BUILD)/obj/server/schema.o: schema.sql
$(BUILD)/bin/tetrapacsd: $(SERVER_OBJ) $(PROTO_OBJ)
	@mkdir -p $(@D)
	$(CXX) $(LDFLAGS) -o $@ $^ $(SERVER_LIBS)
$(BUILD)/bin/tetrapacs-worker: $(WORKER_OBJ) $(PROTO_OBJ)
	@mkdir -p $(@D)
	$(CXX) $(LDFLAGS) -o $@ $^ $(WORKER_LIBS)

$(BUILD)/tests/server_%: $(BUILD)/obj/tests/unit/server_%.o $(SERVER_LIB_OBJ)
	@mkdir -p $(@D)
	$(CXX) $(LDFLAGS) -o $@ $^ $(SERVER_LIBS) $(TEST_LIBS)
$(BUILD)/tests/worker_%: $(BUILD)/obj/tests/unit/worker_%.o $(WORKER_LIB_OBJ)
	@mkdir -p $(@D)
	$(CXX) $(LDFLAGS) -o $@ $^ $(WORKER_LIBS) $(TEST_LIBS)
# Test helper programs (senders, index fillers, bench drivers): each a single file. worker_* and
# server_* tools link that side's module objects; the others only proto/ and the libraries.
$(BUILD)/tools/worker_%: $(BUILD)/obj/tests/tools/worker_%.o $(WORKER_LIB_OBJ)
	@mkdir -p $(@D)
	$(CXX) $(LDFLAGS) -o $@ $^ $(WORKER_LIBS)
$(BUILD)/tools/server_%: $(BUILD)/obj/tests/tools/server_%.o $(SERVER_LIB_OBJ)
	@mkdir -p $(@D)
	$(CXX) $(LDFLAGS) -o $@ $^ $(SERVER_LIBS)
$(BUILD)/tools/%: $(BUILD)/obj/tests/tools/%.o $(PROTO_OBJ)
	@mkdir -p $(@D)
	$(CXX) $(LDFLAGS) -o $@ $^ $(SERVER_LIBS) $(WORKER_LIBS)

$(BUILD)/tools/%.so: tests/preload/%.c
	@mkdir -p $(@D)
	$(CC) $(CFLAGS) -fPIC -shared -o $@ $< -ldl

$(BUILD)/viewer/index.html: $(VIEWER_SRC)
	cd viewer && node build.mjs $(abspath $(BUILD))/viewer

.PHONY: viewer
viewer: $(BUILD)/viewer/index.html

deps:
	bash deploy/install-deps.sh
# install-deps.sh is a fast no-op (dpkg-query only) when every package is present.
deps-ok:
	@bash deploy/install-deps.sh

run: deps-ok
	$(MAKE) -j2 $(BINS) $$([ -d viewer/node_modules ] && command -v npm > /dev/null && echo viewer)
	@mkdir -p var
	$(BUILD)/bin/tetrapacsd --config deploy/tetrapacs.json --data-dir ./var

test: deps-ok
	$(MAKE) -j2 all
	TP_BUILD=$(BUILD) bash tests/run.sh $(T)

sanitize: deps-ok
	$(MAKE) -j2 BUILD=build-san OPT=-O1 SAN="-fsanitize=address,undefined -fno-omit-frame-pointer -fno-sanitize-recover=undefined" all
	ASAN_OPTIONS=detect_leaks=1:abort_on_error=1 UBSAN_OPTIONS=print_stacktrace=1 \
	  TP_BUILD=build-san TP_SANITIZE=1 bash tests/run.sh $(T)

valgrind: deps-ok
	$(MAKE) -j2 all
	TP_BUILD=$(BUILD) TP_VALGRIND=1 bash tests/run.sh unit$(if $(T),/$(T))

fuzz: deps-ok
	bash tests/fuzz/run.sh $(FUZZ_SECONDS)

# The tour runs the built binaries, hence all (which also regenerates proto/errors.md).
docs: all
	TP_BUILD=$(BUILD) bash tests/run.sh integration/docs_

bench: bench-ingest bench-volume bench-seg bench-mesh bench-service bench-api
bench-ingest: all
	TP_BUILD=$(BUILD) bash tests/bench/ingest.sh
bench-volume: all
	TP_BUILD=$(BUILD) bash tests/bench/volume.sh
bench-seg: all
	TP_BUILD=$(BUILD) bash tests/bench/seg.sh
.PHONY: bench-seg-seeds
bench-seg-seeds: all
	TP_BUILD=$(BUILD) bash tests/bench/seg_seeds.sh
bench-mesh: all
	TP_BUILD=$(BUILD) bash tests/bench/mesh.sh
bench-service: all
	TP_BUILD=$(BUILD) bash tests/bench/service.sh
.PHONY: bench-sched
# the scheduler's policies in the simulation (tests/bench/sched.sh, docs/scheduler.md)
bench-sched: all
	TP_BUILD=$(BUILD) bash tests/bench/sched.sh
bench-api: all
	TP_BUILD=$(BUILD) bash tests/bench/api.sh

clean:
	rm -rf build build-san build-fuzz

-include $(shell find $(BUILD)/obj -name '*.d' 2>/dev/null)
