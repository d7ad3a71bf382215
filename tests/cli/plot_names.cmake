# Run by CTest: sac plot on run folders whose name holds a newline and a quote, into an --out path
# and under a --title that hold a newline, must draw the figure: the newline ended a command of the
# gnuplot script (gnuplot failed) and a comment line of the .dat file (its rest read as data).
file(REMOVE_RECURSE ${WORK})
file(MAKE_DIRECTORY ${WORK})
string(ASCII 10 nl)
set(group "odd'${nl}name")
foreach(seed 0 1)
  execute_process(COMMAND ${SAC} train --env point-reach --hidden 64 --batch-size 32 --steps 300 --start-steps 100 --seed ${seed}
                          --eval-episodes 1 --threads 1 --quiet --no-plot --out "${WORK}/${group}-seed${seed}"
                  RESULT_VARIABLE rc ERROR_VARIABLE err)
  if(NOT rc EQUAL 0)
    message(FATAL_ERROR "sac train failed (${rc}): ${err}")
  endif()
endforeach()
set(out "${WORK}/fig${nl}ure")
execute_process(COMMAND ${SAC} plot "${WORK}/${group}-seed0" "${WORK}/${group}-seed1" --out "${out}" --title "two${nl}lines"
                RESULT_VARIABLE rc OUTPUT_VARIABLE stdout ERROR_VARIABLE err)
if(NOT rc EQUAL 0)
  message(FATAL_ERROR "sac plot failed (${rc}): ${stdout}${err}")
endif()
foreach(ext png svg)
  if(NOT EXISTS "${out}.${ext}")
    message(FATAL_ERROR "sac plot did not write ${out}.${ext}")
  endif()
endforeach()
file(READ "${out}.svg" svg)
if(NOT svg MATCHES "name \\(2 seeds\\)")
  message(FATAL_ERROR "the figure's key does not name the curve: ${svg}")
endif()
# Every line of the .dat file is a comment, blank, or three numbers; the curve's comment names it
# on one line.
file(STRINGS "${out}.dat" lines)
foreach(line IN LISTS lines)
  if(NOT line MATCHES "^(#.*|[0-9]+ [-+0-9.e]+ [-+0-9.e]+|)$")
    message(FATAL_ERROR "a line of the .dat file is neither a comment nor data: '${line}'")
  endif()
endforeach()
if(NOT lines MATCHES "# odd'\\\\x0aname \\(2 runs\\)")
  message(FATAL_ERROR "the .dat file's comment does not name the curve on one line: ${lines}")
endif()
