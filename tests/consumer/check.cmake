# Run by CTest: install the build tree into WORK_DIR/prefix, build the consumer project against it
# in Release and in Debug, and run each consumer.
file(REMOVE_RECURSE ${WORK_DIR})
execute_process(COMMAND ${CMAKE_COMMAND} --install ${BUILD_DIR} --prefix ${WORK_DIR}/prefix
  RESULT_VARIABLE rc OUTPUT_QUIET)
if(rc)
  message(FATAL_ERROR "install failed: ${rc}")
endif()
# Release (-O3) and Debug (-O0): a user's project may be either, and what clang emits for an
# importer differs between them (main.cpp says what once failed to link).
foreach(type Release Debug)
  set(dir ${WORK_DIR}/build-${type})
  execute_process(COMMAND ${CMAKE_COMMAND} -S ${SOURCE_DIR} -B ${dir} -G Ninja
      -DCMAKE_CXX_COMPILER=${CXX} -DCMAKE_PREFIX_PATH=${WORK_DIR}/prefix -DCMAKE_BUILD_TYPE=${type}
      "-DCMAKE_CXX_FLAGS=${CXX_FLAGS}" "-DCMAKE_EXE_LINKER_FLAGS=${LINKER_FLAGS}"
    RESULT_VARIABLE rc)
  if(rc)
    message(FATAL_ERROR "configuring the consumer (${type}) failed: ${rc}")
  endif()
  execute_process(COMMAND ${CMAKE_COMMAND} --build ${dir} RESULT_VARIABLE rc)
  if(rc)
    message(FATAL_ERROR "building the consumer (${type}) failed: ${rc}")
  endif()
  execute_process(COMMAND ${dir}/consumer RESULT_VARIABLE rc)
  if(rc)
    message(FATAL_ERROR "the consumer (${type}) failed: ${rc}")
  endif()
endforeach()
