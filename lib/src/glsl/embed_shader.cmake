# cmake -DINPUT=file.frag -DOUTPUT=file.c -DSYMBOL=name -P embed_shader.cmake
#
# Writes OUTPUT defining `const char SYMBOL[]` with the text of INPUT, one C
# string literal per line (no #version line: the loader prepends it).
file(READ "${INPUT}" text)
string(REPLACE "\\" "\\\\" text "${text}")
string(REPLACE "\"" "\\\"" text "${text}")
string(REPLACE "\r" "" text "${text}")
string(REGEX REPLACE "\n" "\\\\n\"\n    \"" text "${text}")
get_filename_component(name "${INPUT}" NAME)
file(WRITE "${OUTPUT}.tmp"
  "/* Generated from shaders/${name} by embed_shader.cmake: do not edit. */\n"
  "extern const char ${SYMBOL}[];\n"
  "const char ${SYMBOL}[] =\n    \"${text}\";\n")
file(RENAME "${OUTPUT}.tmp" "${OUTPUT}")
