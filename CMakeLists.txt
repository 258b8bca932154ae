cmake_minimum_required(VERSION 3.18)
project(motionstream LANGUAGES CXX)

# C++17, or the standard given with -DCMAKE_CXX_STANDARD: 20 builds too, and LibTorch's
# newest headers need it (its CMake package does not say so: docs/install.md).
if(NOT CMAKE_CXX_STANDARD)
  set(CMAKE_CXX_STANDARD 17)
endif()
set(CMAKE_CXX_STANDARD_REQUIRED ON)
set(CMAKE_EXPORT_COMPILE_COMMANDS ON)
if(NOT CMAKE_BUILD_TYPE)
  set(CMAKE_BUILD_TYPE Release)
endif()

find_program(CCACHE_PROGRAM ccache)
if(CCACHE_PROGRAM)
  # ccache refuses precompiled-header compiles unless told these are safe; the base
  # dir makes hits independent of where the clone lives.
  set(CMAKE_CXX_COMPILER_LAUNCHER ${CMAKE_COMMAND} -E env
    CCACHE_SLOPPINESS=pch_defines,time_macros,include_file_mtime,include_file_ctime
    CCACHE_BASEDIR=${PROJECT_SOURCE_DIR} ${CCACHE_PROGRAM})
endif()

# Protobuf before LibTorch: an official LibTorch with protobuf inside defines an empty
# protobuf::libprotobuf target that find_package(Protobuf) would then keep.
find_package(Protobuf REQUIRED)
# LibTorch: Debian's libtorch-dev by default; an official (CUDA) LibTorch through
# -DTorch_DIR=... or CMAKE_PREFIX_PATH builds the same code.
find_package(Torch REQUIRED)
# OpenMP for the few files that split loops with at::parallel_for, with GCC: libgomp,
# LibTorch's own runtime. Clang compiles OpenMP only for its libomp, whose second thread
# pool would not follow LibTorch's thread count, so under clang (the sanitizer and fuzz
# builds) those loops run on one thread.
set(MS_OPENMP_FLAGS "")
if(NOT CMAKE_CXX_COMPILER_ID STREQUAL "Clang")
  find_package(OpenMP REQUIRED)
  set(MS_OPENMP_FLAGS ${OpenMP_CXX_FLAGS})
endif()
find_package(Eigen3 3.3 REQUIRED NO_MODULE)
find_package(yaml-cpp REQUIRED)
find_package(nlohmann_json 3 REQUIRED)
find_package(spdlog REQUIRED)
find_package(fmt REQUIRED)
find_package(HDF5 REQUIRED COMPONENTS CXX)
find_package(ZLIB REQUIRED)
find_path(CXXOPTS_INCLUDE_DIR cxxopts.hpp REQUIRED)
find_package(PkgConfig REQUIRED)
pkg_check_modules(RE2 REQUIRED IMPORTED_TARGET re2)
pkg_check_modules(UTF8PROC REQUIRED IMPORTED_TARGET libutf8proc)
pkg_check_modules(LIBZIP REQUIRED IMPORTED_TARGET libzip)

# Sanitizer and fuzzing builds live in their own build tree (scripts/sanitize.sh,
# scripts/fuzz.sh): every target is instrumented, so the flags are set before any.
option(MS_SANITIZE "Instrument everything with AddressSanitizer and UndefinedBehaviorSanitizer" OFF)
option(MS_FUZZ "Also build the libFuzzer targets of tests/fuzz (needs clang; implies MS_SANITIZE)" OFF)
if(MS_FUZZ)
  if(NOT CMAKE_CXX_COMPILER_ID STREQUAL "Clang")
    message(FATAL_ERROR "MS_FUZZ needs clang (libFuzzer): configure with -DCMAKE_CXX_COMPILER=clang++")
  endif()
  set(MS_SANITIZE ON)
  add_compile_options(-fsanitize=fuzzer-no-link)
endif()
if(MS_SANITIZE)
  # Any finding stops the process, so a test or fuzz run with one fails.
  add_compile_options(-fsanitize=address,undefined -fno-sanitize-recover=undefined -fno-omit-frame-pointer -g)
  add_link_options(-fsanitize=address,undefined)
endif()

# One static library per layer, each linking only the layers below it (the picture is in
# docs/architecture.md, "Layers"); cmake/check_layers.cmake rejects a backward #include at
# configure time.
include(cmake/check_layers.cmake)
ms_check_layers(${PROJECT_SOURCE_DIR})

# configs/tiny.yaml is compiled in: the config used when a command gets no --config.
file(READ ${PROJECT_SOURCE_DIR}/configs/tiny.yaml MS_TINY_YAML)
configure_file(src/config/embedded_config.cpp.in ${PROJECT_BINARY_DIR}/generated/embedded_config.cpp @ONLY)
set_property(DIRECTORY APPEND PROPERTY CMAKE_CONFIGURE_DEPENDS ${PROJECT_SOURCE_DIR}/configs/tiny.yaml)

# ms_layer(NAME FOLDER [DEPS...]): the library of one folder.
function(ms_layer name folder)
  file(GLOB sources CONFIGURE_DEPENDS ${PROJECT_SOURCE_DIR}/${folder}/*.cpp)
  add_library(${name} STATIC ${sources})
  target_link_libraries(${name} PUBLIC ${ARGN})
  target_compile_options(${name} PRIVATE -Wall -Wextra -Wno-missing-field-initializers)
  # Torch headers cost ~20 s per file: one precompiled header (named by its system path,
  # so the compiled header is the same in every clone and ccache hits) serves every layer.
  if(name STREQUAL "ms_util")
    target_precompile_headers(${name} PRIVATE <torch/torch.h>)
  else()
    target_precompile_headers(${name} REUSE_FROM ms_util)
  endif()
endfunction()

# Each third-party library is linked by the lowest layer that uses it (and so reaches the
# layers above it): LibTorch, logging (spdlog, fmt), zlib and libzip (.npz) from ms_util.
# Their compile flags (HDF5's definitions, RE2's -pthread, utf8proc's definition) are all
# ms_util's: GCC uses the one precompiled header only where a file compiles with the
# flags it was made with.
ms_layer(ms_util src/util)
target_include_directories(ms_util PUBLIC ${PROJECT_SOURCE_DIR} ${CXXOPTS_INCLUDE_DIR})
target_link_libraries(ms_util PUBLIC ${TORCH_LIBRARIES} spdlog::spdlog fmt::fmt ZLIB::ZLIB PkgConfig::LIBZIP)
target_compile_definitions(ms_util PUBLIC ${HDF5_CXX_DEFINITIONS} SPDLOG_FMT_EXTERNAL)
# The commit being built, which results name (src/util/build_commit.h): written at every
# build, and only rewritten when it changes.
set(MS_BUILD_COMMIT_CPP ${PROJECT_BINARY_DIR}/generated/build_commit.cpp)
add_custom_target(ms_build_commit
  COMMAND ${CMAKE_COMMAND} -DSOURCE_DIR=${PROJECT_SOURCE_DIR} -DOUT=${MS_BUILD_COMMIT_CPP}
          -P ${PROJECT_SOURCE_DIR}/cmake/build_commit.cmake
  BYPRODUCTS ${MS_BUILD_COMMIT_CPP} VERBATIM)
target_sources(ms_util PRIVATE ${MS_BUILD_COMMIT_CPP})
add_dependencies(ms_util ms_build_commit)
target_compile_options(ms_util PUBLIC $<TARGET_PROPERTY:PkgConfig::RE2,INTERFACE_COMPILE_OPTIONS>
  $<TARGET_PROPERTY:PkgConfig::UTF8PROC,INTERFACE_COMPILE_OPTIONS>)
# Debian's LibTorch multiplies through libblas.so.3, which the system's alternatives point at
# one BLAS. OpenBLAS's OpenMP build runs on LibTorch's own OpenMP threads, one pool instead of
# two fighting over the cores (docs/performance.md, "Threads"): every binary finds it first through an RPATH
# (which, unlike a RUNPATH, also serves the libraries LibTorch loads), whatever the system chose.
set(MS_OPENBLAS_OPENMP_DIR /usr/lib/${CMAKE_LIBRARY_ARCHITECTURE}/openblas-openmp)
if(Torch_DIR MATCHES "^/usr/lib/" AND EXISTS ${MS_OPENBLAS_OPENMP_DIR}/libblas.so.3)
  target_link_options(ms_util INTERFACE -Wl,--disable-new-dtags -Wl,-rpath,${MS_OPENBLAS_OPENMP_DIR})
  message(STATUS "BLAS: OpenBLAS's OpenMP build (${MS_OPENBLAS_OPENMP_DIR}, by RPATH)")
else()
  message(STATUS "BLAS: the system's libblas.so.3 (libopenblas0-openmp puts LibTorch's products on its OpenMP threads)")
endif()
ms_layer(ms_motion src/motion ms_util Eigen3::Eigen)
ms_layer(ms_data src/data ms_motion nlohmann_json::nlohmann_json ${HDF5_CXX_LIBRARIES} ${HDF5_LIBRARIES})
target_include_directories(ms_data PUBLIC ${HDF5_INCLUDE_DIRS})
ms_layer(ms_synth src/synth ms_data)
ms_layer(ms_export src/export ms_motion nlohmann_json::nlohmann_json)
# The model: plain LibTorch modules, in folders by what the paper names (one library).
ms_layer(ms_model src/model ms_util)
file(GLOB MS_MODEL_PARTS CONFIGURE_DEPENDS ${PROJECT_SOURCE_DIR}/src/model/*/*.cpp)
target_sources(ms_model PRIVATE ${MS_MODEL_PARTS})
# The CPU kernels: a backend for the model's passes (src/kernels/cpu_backend.h). Without
# them (-DMS_KERNELS=OFF) the layer is only the `kernels` choice, and every pass runs on
# LibTorch's operators.
option(MS_KERNELS "The hand-written CPU kernels (src/kernels) as the models' backend" ON)
if(MS_KERNELS)
  set(MS_HAVE_KERNELS 1)
  ms_layer(ms_kernels src/kernels ms_model)
else()
  set(MS_HAVE_KERNELS 0)
  add_library(ms_kernels STATIC ${PROJECT_SOURCE_DIR}/src/kernels/kernel_choice.cpp)
  target_link_libraries(ms_kernels PUBLIC ms_model)
  target_compile_options(ms_kernels PRIVATE -Wall -Wextra -Wno-missing-field-initializers)
  target_precompile_headers(ms_kernels REUSE_FROM ms_util)
  message(STATUS "CPU kernels off (MS_KERNELS=OFF): the models run on LibTorch's operators")
endif()
configure_file(src/kernels/kernels_built.h.in ${PROJECT_BINARY_DIR}/generated/src/kernels/kernels_built.h @ONLY)
target_include_directories(ms_kernels PUBLIC ${PROJECT_BINARY_DIR}/generated)
# oneDNN's C++ API (Debian's libdnnl-dev: the library Debian's LibTorch itself runs on)
# packs inference weights once (src/kernels/onednn_kernels.h). Only with the system LibTorch,
# which links that same library (an official LibTorch carries its own oneDNN), and only
# oneDNN 2's API (Debian 12's 2.7; Debian 13's 3.x changed it). Without it, products go
# through LibTorch: -DMS_ONEDNN=OFF chooses that path anywhere.
option(MS_ONEDNN "Inference products on oneDNN-packed weights where oneDNN 2's C++ API is found" ON)
find_path(MS_DNNL_INCLUDE_DIR oneapi/dnnl/dnnl.hpp)
find_library(MS_DNNL_LIBRARY dnnl)
set(MS_DNNL_MAJOR "")
if(MS_DNNL_INCLUDE_DIR AND EXISTS ${MS_DNNL_INCLUDE_DIR}/oneapi/dnnl/dnnl_version.h)
  file(STRINGS ${MS_DNNL_INCLUDE_DIR}/oneapi/dnnl/dnnl_version.h MS_DNNL_MAJOR REGEX "#define DNNL_VERSION_MAJOR ")
  string(REGEX REPLACE ".*DNNL_VERSION_MAJOR ([0-9]+).*" "\\1" MS_DNNL_MAJOR "${MS_DNNL_MAJOR}")
endif()
if(NOT MS_KERNELS)
  # nothing to pack for
elseif(NOT MS_ONEDNN)
  message(STATUS "oneDNN kernels off (MS_ONEDNN=OFF): inference products through LibTorch")
elseif(NOT (MS_DNNL_INCLUDE_DIR AND MS_DNNL_LIBRARY))
  message(STATUS "oneDNN's C++ API not found (libdnnl-dev): inference products through LibTorch")
elseif(NOT Torch_DIR MATCHES "^/usr/lib/")
  message(STATUS "oneDNN kernels off: LibTorch at ${Torch_DIR} carries its own oneDNN; inference products through LibTorch")
elseif(NOT MS_DNNL_MAJOR STREQUAL "2")
  message(STATUS "oneDNN kernels off: they are written for oneDNN 2's API, found ${MS_DNNL_MAJOR}; inference products through LibTorch")
else()
  set_source_files_properties(${PROJECT_SOURCE_DIR}/src/kernels/onednn_kernels.cpp PROPERTIES
    COMPILE_DEFINITIONS MS_HAVE_ONEDNN=1 SKIP_PRECOMPILE_HEADERS ON)
  if(NOT MS_DNNL_INCLUDE_DIR STREQUAL "/usr/include")
    set_property(SOURCE ${PROJECT_SOURCE_DIR}/src/kernels/onednn_kernels.cpp APPEND PROPERTY INCLUDE_DIRECTORIES ${MS_DNNL_INCLUDE_DIR})
  endif()
  target_link_libraries(ms_kernels PUBLIC ${MS_DNNL_LIBRARY})
  message(STATUS "oneDNN ${MS_DNNL_MAJOR} ${MS_DNNL_LIBRARY}: inference products on packed weights")
endif()
ms_layer(ms_text src/text ms_model ms_data PkgConfig::RE2 PkgConfig::UTF8PROC)
ms_layer(ms_config src/config ms_util yaml-cpp)
target_sources(ms_config PRIVATE ${PROJECT_BINARY_DIR}/generated/embedded_config.cpp)
ms_layer(ms_runtime src/runtime ms_text ms_model ms_data)
ms_layer(ms_pipeline src/pipeline ms_runtime)
ms_layer(ms_stream src/stream ms_pipeline ms_export)
ms_layer(ms_eval eval ms_stream)
ms_layer(ms_train train ms_eval ms_kernels ms_config)
ms_layer(ms_bench src/bench ms_train)
# The optimizer's one-pass update vectorises only where sqrt need not set errno. It and
# dropout's mask split their loops over LibTorch's OpenMP threads (at::parallel_for runs
# its body on one thread in code compiled without OpenMP), and so do the inference
# kernels, through the kernel team (src/kernels/kernel_team.h). They skip the precompiled
# header, compiled without these flags.
set_source_files_properties(${PROJECT_SOURCE_DIR}/train/fused_adamw.cpp PROPERTIES
  COMPILE_OPTIONS "-fno-math-errno;${MS_OPENMP_FLAGS}" SKIP_PRECOMPILE_HEADERS ON)
set_source_files_properties(${PROJECT_SOURCE_DIR}/src/kernels/fast_dropout.cpp ${PROJECT_SOURCE_DIR}/src/kernels/kernel_team.cpp
  PROPERTIES COMPILE_OPTIONS "${MS_OPENMP_FLAGS}" SKIP_PRECOMPILE_HEADERS ON)
if(MS_OPENMP_FLAGS)  # the runtime only, for the layers of those files: no flag on other files
  target_link_libraries(ms_train PUBLIC ${OpenMP_CXX_LIBRARIES})
  if(MS_KERNELS)
    target_link_libraries(ms_kernels PUBLIC ${OpenMP_CXX_LIBRARIES})
  endif()
endif()
target_link_libraries(ms_train PUBLIC protobuf::libprotobuf)
# What this LibTorch offers where its API changed (src/util/libtorch_compat.h), by compiling
# and linking a line of it: autocast's per-device-type functions (in 2.x), the fused
# attention with an explicit scale (2.1 on), and c10d's NCCL
# process group (distributed.backend nccl), which only a CUDA LibTorch built with NCCL has.
# The NCCL header declares its class under USE_C10D_NCCL, which LibTorch's package exports
# where it has NCCL; defined here too for a package that does not.
option(MS_NCCL "The NCCL process group for data-parallel runs on CUDA, where the LibTorch has it" ON)
include(CheckCXXSourceCompiles)
set(CMAKE_REQUIRED_INCLUDES ${TORCH_INCLUDE_DIRS})
set(CMAKE_REQUIRED_LIBRARIES ${TORCH_LIBRARIES})
set(CMAKE_REQUIRED_DEFINITIONS ${TORCH_CXX_FLAGS})
check_cxx_source_compiles("#include <ATen/autocast_mode.h>
  int main() { return at::autocast::is_autocast_enabled(at::kCPU) ? 1 : 0; }" MS_TORCH_AUTOCAST_BY_DEVICE)
check_cxx_source_compiles("#include <ATen/ATen.h>
  int main() {
    const at::Tensor q = at::zeros({1, 1, 2, 4});
    return at::scaled_dot_product_attention(q, q, q, c10::nullopt, 0.0, false, 0.5).defined() ? 0 : 1;
  }" MS_TORCH_SDPA)
if(MS_NCCL AND TORCH_CUDA_LIBRARIES)
  list(APPEND CMAKE_REQUIRED_DEFINITIONS -DUSE_C10D_NCCL)
  check_cxx_source_compiles("#include <torch/csrc/distributed/c10d/ProcessGroupNCCL.hpp>
    int main() { return c10d::ProcessGroupNCCL::Options::create() ? 0 : 1; }" MS_TORCH_HAS_NCCL)
endif()
unset(CMAKE_REQUIRED_INCLUDES)
unset(CMAKE_REQUIRED_LIBRARIES)
unset(CMAKE_REQUIRED_DEFINITIONS)
if(MS_TORCH_AUTOCAST_BY_DEVICE)
  target_compile_definitions(ms_util PUBLIC MS_TORCH_AUTOCAST_BY_DEVICE=1)
endif()
if(MS_TORCH_SDPA)
  target_compile_definitions(ms_util PUBLIC MS_TORCH_SDPA=1)
  message(STATUS "attention: LibTorch's scaled_dot_product_attention on the reference path (but bfloat16 and half on the CPU)")
else()
  message(STATUS "attention: this LibTorch has no scaled_dot_product_attention with a scale; its products on the reference path")
endif()
if(MS_TORCH_HAS_NCCL)
  set_source_files_properties(${PROJECT_SOURCE_DIR}/train/distributed.cpp PROPERTIES
    COMPILE_DEFINITIONS "MS_HAVE_NCCL=1;USE_C10D_NCCL")
  message(STATUS "NCCL: distributed.backend nccl available")
else()
  message(STATUS "NCCL: not in this LibTorch (a CUDA build with NCCL has it); data-parallel runs use Gloo")
endif()
ms_layer(ms_experiment src/experiment ms_train)
# The live studio (src/serve, `motionstream serve`) is the one layer that needs cpp-httplib,
# so a machine without it still builds everything else. Debian's libcpp-httplib-dev ships a
# pkg-config module; cpp-httplib's own CMake install, the package httplib.
option(MS_STUDIO "The live studio (motionstream serve): needs cpp-httplib" ON)
set(MS_HAVE_STUDIO OFF)
if(MS_STUDIO)
  pkg_check_modules(HTTPLIB QUIET IMPORTED_TARGET cpp-httplib)
  if(HTTPLIB_FOUND)
    set(MS_HAVE_STUDIO ON)
    set(MS_HTTPLIB PkgConfig::HTTPLIB)
    message(STATUS "studio: cpp-httplib ${HTTPLIB_VERSION} (pkg-config)")
  else()
    find_package(httplib CONFIG QUIET)
    if(httplib_FOUND)
      set(MS_HAVE_STUDIO ON)
      set(MS_HTTPLIB httplib::httplib)
      message(STATUS "studio: cpp-httplib ${httplib_VERSION} (${httplib_DIR})")
    else()
      message(STATUS "studio off: cpp-httplib not found (neither the pkg-config module cpp-httplib nor the CMake "
                     "package httplib), so no `motionstream serve`; install libcpp-httplib-dev (Debian; "
                     "scripts/setup.sh does) or cpp-httplib under CMAKE_PREFIX_PATH and configure again")
    endif()
  endif()
else()
  message(STATUS "studio off: MS_STUDIO=OFF, so no `motionstream serve`")
endif()
if(MS_HAVE_STUDIO)
  ms_layer(ms_serve src/serve ms_stream)
  target_link_libraries(ms_serve PUBLIC ${MS_HTTPLIB})
  target_link_libraries(ms_bench PUBLIC ms_serve)  # bench serve drives the server's engine
else()
  set_source_files_properties(${PROJECT_SOURCE_DIR}/src/bench/serve_benchmark.cpp PROPERTIES HEADER_FILE_ONLY ON)
endif()

# One binary, git-style subcommands; commands register themselves (src/cli/command.h).
file(GLOB MS_CLI_SOURCES CONFIGURE_DEPENDS ${PROJECT_SOURCE_DIR}/src/cli/*.cpp)
if(NOT MS_HAVE_STUDIO)
  list(REMOVE_ITEM MS_CLI_SOURCES ${PROJECT_SOURCE_DIR}/src/cli/serve_command.cpp
                                  ${PROJECT_SOURCE_DIR}/src/cli/bench_serve_command.cpp)
endif()
add_executable(motionstream ${MS_CLI_SOURCES})
# jemalloc replaces malloc in the binary (src/cli/process_policy.cpp says why); under
# AddressSanitizer its own allocator must serve malloc.
target_link_libraries(motionstream PRIVATE ms_bench ms_synth ms_experiment $<TARGET_NAME_IF_EXISTS:ms_serve>)
if(NOT MS_SANITIZE)
  find_library(MS_JEMALLOC jemalloc REQUIRED)
  target_link_libraries(motionstream PRIVATE ${MS_JEMALLOC})
endif()
target_compile_options(motionstream PRIVATE -Wall -Wextra -Wno-missing-field-initializers)
target_precompile_headers(motionstream REUSE_FROM ms_util)

include(CTest)
if(BUILD_TESTING)
  find_package(GTest REQUIRED)
  include(GoogleTest)
  # Each test's environment, one variable a property: gtest_discover_tests splits its
  # PROPERTIES at every ';', so a list would pass only its first entry. The sample data
  # comes from the caller's $MS_SHARED_DATA (ctest passes its environment on,
  # MS_REQUIRE_SAMPLE_DATA too).
  set(MS_TEST_ENV ENVIRONMENT "OMP_WAIT_POLICY=PASSIVE" ENVIRONMENT_MODIFICATION "MS_SOURCE_DIR=set:${PROJECT_SOURCE_DIR}")
  file(GLOB MS_TEST_SOURCES CONFIGURE_DEPENDS ${PROJECT_SOURCE_DIR}/tests/*_test.cpp)
  list(REMOVE_ITEM MS_TEST_SOURCES ${PROJECT_SOURCE_DIR}/tests/pipeline_smoke_test.cpp)
  if(NOT MS_KERNELS)  # the kernels' own tests; tests/kernel_choice_test.cpp holds for both builds
    foreach(name few_row_attention few_row_block few_row_matmul kernel_team layer_norm onednn_kernels)
      list(REMOVE_ITEM MS_TEST_SOURCES ${PROJECT_SOURCE_DIR}/tests/${name}_test.cpp)
    endforeach()
  endif()
  if(NOT MS_HAVE_STUDIO)
    list(REMOVE_ITEM MS_TEST_SOURCES ${PROJECT_SOURCE_DIR}/tests/serve_test.cpp)
  endif()
  # The fuzz targets too: tests/fuzz_corpus_test.cpp runs them on their committed corpora.
  file(GLOB MS_FUZZ_TARGET_SOURCES CONFIGURE_DEPENDS ${PROJECT_SOURCE_DIR}/tests/fuzz/*_fuzz.cpp)
  add_executable(motionstream_tests ${MS_TEST_SOURCES} ${MS_FUZZ_TARGET_SOURCES} ${PROJECT_SOURCE_DIR}/tests/kernels_environment.cpp)
  target_link_libraries(motionstream_tests PRIVATE ms_bench ms_synth ms_experiment $<TARGET_NAME_IF_EXISTS:ms_serve>
    GTest::gtest_main)
  target_precompile_headers(motionstream_tests REUSE_FROM ms_util)
  add_dependencies(motionstream_tests motionstream)
  # Labels (ctest -L unit | -L integration): `integration` runs the motionstream binary
  # end to end; `unit` is everything else, a few minutes at most on 2 cores.
  set(MS_INTEGRATION_TESTS "*Cli.*")
  gtest_discover_tests(motionstream_tests TEST_FILTER "-${MS_INTEGRATION_TESTS}"
    PROPERTIES LABELS unit ${MS_TEST_ENV} DISCOVERY_TIMEOUT 60)
  gtest_discover_tests(motionstream_tests TEST_FILTER "${MS_INTEGRATION_TESTS}"
    PROPERTIES LABELS integration ${MS_TEST_ENV} DISCOVERY_TIMEOUT 60)
  # The smoke run of the whole pipeline: its stages share one run directory and run in
  # order in one process, so it is one ctest test.
  add_executable(motionstream_smoke ${PROJECT_SOURCE_DIR}/tests/pipeline_smoke_test.cpp)
  target_link_libraries(motionstream_smoke PRIVATE ms_util nlohmann_json::nlohmann_json GTest::gtest_main)
  target_include_directories(motionstream_smoke PRIVATE ${PROJECT_BINARY_DIR}/generated)  # tests/test_support.h
  if(MS_HAVE_STUDIO)  # its Serve stage drives the studio over HTTP
    target_link_libraries(motionstream_smoke PRIVATE ${MS_HTTPLIB})
    target_compile_definitions(motionstream_smoke PRIVATE MS_HAVE_STUDIO)
  endif()
  target_precompile_headers(motionstream_smoke REUSE_FROM ms_util)
  add_dependencies(motionstream_smoke motionstream)
  add_test(NAME PipelineSmoke COMMAND motionstream_smoke)
  # COST: the longest test starts first, beside the rest.
  # Under the sanitizers the smoke run took 27 minutes on 2 shared cores (scripts/sanitize.sh).
  if(MS_SANITIZE)
    set(MS_SMOKE_TIMEOUT 5400)
  else()
    set(MS_SMOKE_TIMEOUT 1800)
  endif()
  set_tests_properties(PipelineSmoke PROPERTIES LABELS integration ${MS_TEST_ENV} TIMEOUT ${MS_SMOKE_TIMEOUT}
                       COST 10000)
endif()

# libFuzzer targets, one per parser of outside input: tests/fuzz/<name>_fuzz.cpp ->
# fuzz_<name>, linked with the layer holding that parser only (fewer libraries to build
# before fuzzing starts), run by scripts/fuzz.sh on its corpus tests/fuzz/corpus/<name>.
if(MS_FUZZ)
  foreach(entry npy:ms_util caption_line:ms_data babel_json:ms_data packed:ms_data config:ms_train
                bvh:ms_export prompts:ms_stream pickle:ms_eval checkpoint:ms_runtime)
    string(REPLACE ":" ";" parts ${entry})
    list(GET parts 0 name)
    list(GET parts 1 layer)
    add_executable(fuzz_${name} ${PROJECT_SOURCE_DIR}/tests/fuzz/${name}_fuzz.cpp ${PROJECT_SOURCE_DIR}/tests/fuzz/fuzz_main.cpp)
    target_link_libraries(fuzz_${name} PRIVATE ${layer})
    target_link_options(fuzz_${name} PRIVATE -fsanitize=fuzzer)
    target_precompile_headers(fuzz_${name} REUSE_FROM ms_util)
  endforeach()
endif()
