/* QEMU mps2-an386: 4 MiB of SSRAM1 at 0 holds the code ("flash"), 4 MiB
   of SSRAM2/3 at 0x2000_0000 the data. The budgets the firmware is held to
   (256 KiB of flash, 128 KiB of RAM) are checked by the HIL report, not
   here, so that an over-budget build still runs and reports its size. */
MEMORY
{
  FLASH : ORIGIN = 0x00000000, LENGTH = 4096K
  RAM   : ORIGIN = 0x20000000, LENGTH = 4096K
}
