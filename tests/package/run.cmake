# Installs bmpc from BUILD_DIR into a fresh prefix, then configures, builds and runs a
# consumer project that finds it with find_package(bmpc CONFIG REQUIRED).
file(REMOVE_RECURSE ${WORK_DIR})
set(prefix ${WORK_DIR}/prefix)

function(run)
  execute_process(COMMAND ${ARGN} RESULT_VARIABLE result OUTPUT_VARIABLE out ERROR_VARIABLE err)
  if(NOT result EQUAL 0)
    message(FATAL_ERROR "command failed (${result}): ${ARGN}\n${out}\n${err}")
  endif()
  set(last_output "${out}" PARENT_SCOPE)
endfunction()

run(${CMAKE_COMMAND} --install ${BUILD_DIR} --prefix ${prefix})
foreach(file include/bmpc/bmpc.hpp share/cmake/bmpc/bmpcConfig.cmake
             share/cmake/bmpc/bmpcConfigVersion.cmake share/cmake/bmpc/bmpcTargets.cmake)
  if(NOT EXISTS ${prefix}/${file})
    message(FATAL_ERROR "not installed: ${file}")
  endif()
endforeach()
run(${CMAKE_COMMAND} -S ${CONSUMER_DIR} -B ${WORK_DIR}/build -G ${GENERATOR}
    -DCMAKE_BUILD_TYPE=Release -DCMAKE_CXX_COMPILER=${CXX} -DCMAKE_PREFIX_PATH=${prefix})
run(${CMAKE_COMMAND} --build ${WORK_DIR}/build)
run(${WORK_DIR}/build/consumer)
if(NOT last_output MATCHES "consumer ok: bmpc ${VERSION},")
  message(FATAL_ERROR "unexpected consumer output (expected version ${VERSION}): ${last_output}")
endif()
message(STATUS "${last_output}")

# The MuJoCo programs, when built, install with their models and find them there.
if(EXISTS ${prefix}/bin/bmpc-train)
  if(NOT EXISTS ${prefix}/share/bmpc/mujoco/pendulum.xml)
    message(FATAL_ERROR "bmpc-train is installed without its models")
  endif()
  run(${CMAKE_COMMAND} -E env --unset=BMPC_MUJOCO_MODELS ${prefix}/bin/bmpc-train --task pendulum-swingup
      --steps 500 --eval-episodes 0 --out ${WORK_DIR}/run)
  if(NOT last_output MATCHES "final evaluation")
    message(FATAL_ERROR "unexpected installed bmpc-train output: ${last_output}")
  endif()
endif()
