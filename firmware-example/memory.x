/* The STM32F405RG of QEMU's netduinoplus2: 1 MiB of flash at 0x0800_0000,
   128 KiB of SRAM at 0x2000_0000 (QEMU maps 192 KiB there) and the 64 KiB
   CCM at 0x1000_0000, which the firmware leaves to the robot's own code
   (QEMU does not map it).

   RAM is the chip's 128 KiB, not QEMU's 192, so the link holds the
   firmware to the chip: 115 828 B of statics and 14 920 B of reserved
   stack, 130 748 B of 131 072 (the HIL's `budget` reports it). */
MEMORY
{
  FLASH : ORIGIN = 0x08000000, LENGTH = 1024K
  RAM   : ORIGIN = 0x20000000, LENGTH = 128K
}

/* The stack, reserved: the thread's (main's) measured peak and a margin,
   and the exception handlers' own. The thread runs on the process stack
   (PSP) and the handlers on the main stack (MSP) above it, so that a
   thread stack overflow faults into a handler that still has a stack.
   Measured peaks (`hil --target qemu`, serial and CAN, the thread's):
   boot 2 892 B, control loop 8 984 B (with the course's model, path and
   configuration uploads). The margin, 4 KiB (about 45 %), is for the
   paths the test course does not take (the fault scenarios) and for a
   build that inlines differently. */
_stack_peak_measured = 8984;
_stack_margin = 4096;
_handler_stack_bytes = ALIGN(_handler_stack_peak_measured + _handler_stack_margin, 8);
_thread_stack_bytes = ALIGN(_stack_peak_measured + _stack_margin, 8);

/* The handlers' (main) stack, painted at boot like the thread's: its
   measured peak (the wire test's forced faults, `hil.rs`: a HardFault and
   a stack overflow 1 324 B, their semihosting report included; a panic
   runs on the thread's stack) and a margin of 512 B (about 39 %) for a
   fault taken inside an interrupt handler (its frame and the FPU's
   context stacked as well), which the test does not force. */
_handler_stack_peak_measured = 1324;
_handler_stack_margin = 512;

/* At the bottom of RAM, below the statics: an overflow of the thread
   stack runs below 0x2000_0000, into memory that is not there, and faults
   there instead of overwriting the statics above. */
SECTIONS
{
  .stack (NOLOAD) : ALIGN(8)
  {
    _stack_end = .;
    . += _thread_stack_bytes;
    . = ALIGN(8);
    _thread_stack_start = .;
    . += _handler_stack_bytes;
    . = ALIGN(8);
    _stack_start = .;
  } > RAM
} INSERT BEFORE .data;

ASSERT(_stack_end == ORIGIN(RAM), "
ERROR(infeat-firmware): the stack is not at the bottom of RAM: an overflow
would run into the statics instead of faulting.");
ASSERT(__euninit - ORIGIN(RAM) <= LENGTH(RAM), "
ERROR(infeat-firmware): the statics and the reserved stack do not fit RAM.");
