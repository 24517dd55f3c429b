/* mps2-an386 (Cortex-M4F): code in ZBT SSRAM1 at 0, data in SSRAM2 at 0x20000000.
   RAM is limited to 64 KiB to look like the small MCU the firmware targets. */
MEMORY
{
  FLASH : ORIGIN = 0x00000000, LENGTH = 4M
  RAM   : ORIGIN = 0x20000000, LENGTH = 64K
}
