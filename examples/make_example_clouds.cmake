# SPDX-License-Identifier: BSD-3-Clause
# Writes the example programs' test clouds: cmake -DOUTPUT_DIR=DIR -P make_example_clouds.cmake
# Four ASCII PCD files of 64 x 64 points from deterministic formulas (no data files, no network): a bowl, a saddle,
# sawtooth ridges, and the saddle again with a few centimetres of pseudo-random noise (the query of map_and_query).
# CMake's math() is integer-only, so coordinates are computed in centimetres and printed as metres. The surfaces
# lie within 30 m of the origin (the default model keeps points within 30 m of the sensor).
if(NOT OUTPUT_DIR)
  message(FATAL_ERROR "usage: cmake -DOUTPUT_DIR=DIR -P make_example_clouds.cmake")
endif()
file(MAKE_DIRECTORY "${OUTPUT_DIR}")

# centimetres -> "[-]M.CC"
function(cm_to_m cm out)
  set(sign "")
  if(cm LESS 0)
    set(sign "-")
    math(EXPR cm "-(${cm})")
  endif()
  math(EXPR whole "${cm} / 100")
  math(EXPR frac "${cm} % 100")
  if(frac LESS 10)
    set(frac "0${frac}")
  endif()
  set(${out} "${sign}${whole}.${frac}" PARENT_SCOPE)
endfunction()

set(side 64)
math(EXPR count "${side} * ${side}")
foreach(shape bowl saddle ridges saddle_noisy)
  set(points "")
  set(i 0)
  while(i LESS count)
    math(EXPR u "${i} % ${side}")
    math(EXPR v "${i} / ${side}")
    math(EXPR x "${u} * 40")            # 0 .. 25.2 m
    math(EXPR y "(${v} - 32) * 40")     # -12.8 .. 12.4 m
    if(shape STREQUAL "bowl")
      math(EXPR z "((${u} - 32) * (${u} - 32) + (${v} - 32) * (${v} - 32)) * 400 / 2048")
    elseif(shape STREQUAL "ridges")
      math(EXPR z "(${u} % 8) * 60")
    else()
      math(EXPR z "(${u} - 32) * (${v} - 32) * 400 / 1024")
      if(shape STREQUAL "saddle_noisy")
        math(EXPR z "${z} + (${i} * 7919) % 21 - 10")
      endif()
    endif()
    cm_to_m(${x} xs)
    cm_to_m(${y} ys)
    cm_to_m(${z} zs)
    string(APPEND points "${xs} ${ys} ${zs}\n")
    math(EXPR i "${i} + 1")
  endwhile()
  file(WRITE "${OUTPUT_DIR}/${shape}.pcd"
       "# .PCD v0.7 - Point Cloud Data file format\nVERSION 0.7\nFIELDS x y z\nSIZE 4 4 4\nTYPE F F F\n"
       "COUNT 1 1 1\nWIDTH ${count}\nHEIGHT 1\nVIEWPOINT 0 0 0 1 0 0 0\nPOINTS ${count}\nDATA ascii\n${points}")
endforeach()
