# cmake -DCLI=path/to/sphnb-search -DWORK=dir -P cli_glsl.cmake
#
# sphnb-search --backend glsl against --backend cpu on a text file of
# pseudo-random points: the counts and pairs files must be byte for byte the
# same, and the JSON line must name the GLSL backend. Prints "skipped:"
# (ctest's SKIP_REGULAR_EXPRESSION) when GLSL cannot start (no EGL display).
file(MAKE_DIRECTORY "${WORK}")
set(points "${WORK}/points.txt")
set(text "x y z\n")
string(RANDOM LENGTH 1 RANDOM_SEED 7 ALPHABET "0" unused) # fixed points
foreach(i RANGE 2999)
  string(RANDOM LENGTH 6 ALPHABET "0123456789" a)
  string(RANDOM LENGTH 6 ALPHABET "0123456789" b)
  string(RANDOM LENGTH 6 ALPHABET "0123456789" c)
  string(APPEND text "0.${a} 0.${b} 0.${c}\n")
endforeach()
file(WRITE "${points}" "${text}")

foreach(backend cpu glsl)
  execute_process(
    COMMAND "${CLI}" --radius 0.06 --backend ${backend} --counts "${WORK}/counts_${backend}.bin"
            --pairs "${WORK}/pairs_${backend}.bin" --order sorted "${points}"
    RESULT_VARIABLE rc OUTPUT_VARIABLE out ERROR_VARIABLE err)
  if(NOT rc EQUAL 0)
    if(backend STREQUAL "glsl" AND err MATCHES "EGL")
      message("skipped: ${err}")
      return()
    endif()
    message(FATAL_ERROR "sphnb-search --backend ${backend} failed (${rc}): ${err}")
  endif()
  set(json_${backend} "${out}")
endforeach()
if(NOT json_glsl MATCHES "\"backend\":\"glsl\"")
  message(FATAL_ERROR "JSON line does not name the GLSL backend: ${json_glsl}")
endif()
foreach(what counts pairs)
  file(SHA256 "${WORK}/${what}_cpu.bin" cpu)
  file(SHA256 "${WORK}/${what}_glsl.bin" glsl)
  if(NOT cpu STREQUAL glsl)
    message(FATAL_ERROR "--backend glsl wrote different ${what} than --backend cpu")
  endif()
endforeach()
message("glsl: ${json_glsl}")
