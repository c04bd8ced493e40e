# Writes OUT: the arm constants header IN with M1's upper servo limit lowered to M1_HIGH_CDEG,
# for a test-only firmware image (CMakeLists.txt). Every other number stays the URDF's.
file(READ ${IN} header)
string(REGEX REPLACE "#define BRACCIO_SERVO_HIGH_CDEG {[0-9]+,"
       "#define BRACCIO_SERVO_HIGH_CDEG {${M1_HIGH_CDEG}," narrowed "${header}")
if(narrowed STREQUAL header)
  message(FATAL_ERROR "${IN} has no BRACCIO_SERVO_HIGH_CDEG to narrow")
endif()
file(WRITE ${OUT}
     "/* TEST ONLY: M1 at most ${M1_HIGH_CDEG} cdeg (firmware/avr/narrow_limit.cmake). */\n"
     "${narrowed}")
