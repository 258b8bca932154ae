# The layers of motionstream and what each may include (DAG, lowest first). Run at
# configure time: a backward include fails the build before anything compiles.
#   folder : the folders its files may include (besides itself)
# Options headers (*_options.h) include no project header but other options headers and the
# declaration API (src/util/option_declarations.h): the run's config (train/run_config.h)
# gathers them all, and they stay free of LibTorch but for torch/arg.h.
set(MS_LAYERS
  "src/util:"
  "src/motion:src/util"
  "src/data:src/util,src/motion"
  "src/synth:src/util,src/motion,src/data"
  "src/export:src/util,src/motion"
  "src/model/nn:src/util"
  "src/model/vq:src/util,src/model/nn"
  "src/model/transformer:src/util,src/model/nn"
  "src/model:src/util,src/model/nn,src/model/vq,src/model/transformer"
  "src/kernels:src/util,src/model/nn,src/model/vq,src/model/transformer,src/model"
  "src/text:src/util,src/motion,src/data,src/model/nn,src/model/vq,src/model/transformer,src/model"
  "src/config:src/util"
  "src/runtime:src/util,src/motion,src/data,src/model/nn,src/model/vq,src/model/transformer,src/model,src/text"
  "src/pipeline:src/util,src/motion,src/data,src/model/nn,src/model/vq,src/model/transformer,src/model,src/text,src/runtime"
  "src/stream:src/util,src/motion,src/data,src/model/nn,src/model/vq,src/model/transformer,src/model,src/text,src/runtime,src/pipeline,src/export"
  "eval:src/util,src/motion,src/data,src/model/nn,src/model/vq,src/model/transformer,src/model,src/text,src/runtime,src/pipeline,src/stream,src/export"
  "train:src/util,src/motion,src/data,src/model/nn,src/model/vq,src/model/transformer,src/model,src/text,src/config,src/runtime,src/pipeline,src/stream,src/export,eval,src/kernels"
  "src/bench:src/util,src/motion,src/data,src/model/nn,src/model/vq,src/model/transformer,src/model,src/text,src/config,src/runtime,src/pipeline,src/stream,src/serve,src/export,eval,train,src/kernels"
  "src/experiment:src/util,src/config,eval,train"
  "src/serve:src/util,src/motion,src/data,src/model/nn,src/model/vq,src/model/transformer,src/model,src/text,src/runtime,src/pipeline,src/stream,src/export"
)

function(ms_check_layers root)
  set(problems "")
  foreach(entry ${MS_LAYERS})
    string(REPLACE ":" ";" parts "${entry}")
    list(GET parts 0 folder)
    list(LENGTH parts n)
    set(allowed "${folder}")
    if(n GREATER 1)
      list(GET parts 1 below)
      string(REPLACE "," ";" below "${below}")
      list(APPEND allowed ${below})
    endif()
    string(REPLACE ";" ", " allowed_text "${allowed}")
    file(GLOB files "${root}/${folder}/*.h" "${root}/${folder}/*.cpp")
    foreach(file ${files})
      file(STRINGS "${file}" includes REGEX "^#include \"[^\"]+\"")
      get_filename_component(name "${file}" NAME)
      foreach(line ${includes})
        string(REGEX REPLACE "^#include \"([^\"]+)\".*" "\\1" header "${line}")
        get_filename_component(header_dir "${header}" DIRECTORY)
        if(name MATCHES "_options\\.h$" AND NOT header MATCHES "_options\\.h$"
           AND NOT header STREQUAL "src/util/option_declarations.h")
          list(APPEND problems "${folder}/${name} includes ${header}: an options header includes only options headers and src/util/option_declarations.h")
        elseif(NOT header_dir IN_LIST allowed)
          list(APPEND problems "${folder}/${name} includes ${header}: ${folder} may include only ${allowed_text}")
        endif()
      endforeach()
    endforeach()
  endforeach()
  if(problems)
    string(REPLACE ";" "\n  " text "${problems}")
    message(FATAL_ERROR "layer violations (cmake/check_layers.cmake):\n  ${text}")
  endif()
endfunction()
