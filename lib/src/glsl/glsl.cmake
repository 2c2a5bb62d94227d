# GLSL backend (included from lib/CMakeLists.txt before add_library when
# SPHNB_WITH_GLSL is ON). Adds the backend's sources to sphnb_sources, sets
# SPHNB_HAS_GLSL and defines sphnb_add_glsl(target), which links EGL, OpenGL
# and GLEW privately and embeds the shaders of ${PROJECT_SOURCE_DIR}/shaders.
#
# Each shader becomes a C string at build time: embed_shader.cmake runs in
# cmake -P mode from an add_custom_command that depends on the shader file,
# so editing a shader rebuilds the library. Nothing reads shader files at run
# time.

find_package(OpenGL REQUIRED COMPONENTS OpenGL EGL)
find_package(GLEW REQUIRED)

set(SPHNB_HAS_GLSL 1)
list(APPEND sphnb_sources
  src/glsl/glsl_backend.c
  src/glsl/glsl_egl.c
  src/glsl/glsl_passes.c)

set(SPHNB_GLSL_DIR ${CMAKE_CURRENT_LIST_DIR})
set(SPHNB_SHADER_NAMES fullscreen.vert slotLayout.glsl gridMap.frag bitonicSort.frag bitonicTile.frag cellRanges.frag
  cellStarts.frag reorder.frag neighbourMap.frag)

function(sphnb_add_glsl target)
  set(out_dir ${CMAKE_CURRENT_BINARY_DIR}/src/glsl)
  set(generated)
  foreach(name IN LISTS SPHNB_SHADER_NAMES)
    string(REPLACE "." "_" symbol "${name}")
    set(src ${PROJECT_SOURCE_DIR}/shaders/${name})
    set(dst ${out_dir}/shader_${symbol}.c)
    add_custom_command(OUTPUT ${dst}
      COMMAND ${CMAKE_COMMAND} -DINPUT=${src} -DOUTPUT=${dst} -DSYMBOL=sphnb__shader_${symbol}
              -P ${SPHNB_GLSL_DIR}/embed_shader.cmake
      DEPENDS ${src} ${SPHNB_GLSL_DIR}/embed_shader.cmake
      COMMENT "Embedding shader ${name}"
      VERBATIM)
    list(APPEND generated ${dst})
  endforeach()
  target_sources(${target} PRIVATE ${generated})
  target_link_libraries(${target} PRIVATE OpenGL::EGL OpenGL::OpenGL GLEW::GLEW)
endfunction()
