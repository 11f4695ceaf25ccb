function [args, picked] = lpvsid_options(opts, names)
%LPVSID_OPTIONS Name-value pairs OPTS as the binary's flags.
%   Each name is a flag of the command line without its leading dashes
%   ('reg', 'refine-iterations'; underscores may stand for the dashes, and
%   case does not matter). A char value is passed as given; a real number
%   as its shortest exact decimal (17 significant digits at most); a
%   vector as its numbers separated by commas; true as the bare switch
%   ('bilinear', true) and false as nothing. The names in NAMES are not
%   passed on but returned in the struct PICKED (dashes as underscores).
if mod(numel(opts), 2) ~= 0
  error('lpvsid:options', 'lpvsid: options come as name-value pairs; got an odd number (%d) of them', numel(opts));
end
args = {};
picked = struct();
for i = 1:2:numel(opts)
  name = opts{i};
  value = opts{i + 1};
  if ~ischar(name) || isempty(name)
    error('lpvsid:options', 'lpvsid: option %d: expected a name (text), got a %s', (i + 1) / 2, class(name));
  end
  flag = strrep(lower(name), '_', '-');
  flag = regexprep(flag, '^-+', '');
  if any(strcmp(flag, names))
    picked.(strrep(flag, '-', '_')) = value;
    continue
  end
  if islogical(value) && isscalar(value)
    if value
      args{end + 1} = ['--' flag]; %#ok<AGROW>
    end
  elseif ischar(value)
    args = [args, {['--' flag], value}]; %#ok<AGROW>
  elseif isnumeric(value) && isreal(value) && ~isempty(value)
    args = [args, {['--' flag], lpvsid_number(value)}]; %#ok<AGROW>
  else
    error('lpvsid:options', 'lpvsid: option ''%s'': expected text, a real number or true/false, got a %s', name, class(value));
  end
end
end

function s = lpvsid_number(v)
parts = cell(1, numel(v));
for k = 1:numel(v)
  x = double(v(k));
  if ~isfinite(x)
    error('lpvsid:options', 'lpvsid: option value %g is not finite', x);
  end
  % The shortest of %.15g, %.16g, %.17g that reads back as x.
  for digits = 15:17
    parts{k} = sprintf('%.*g', digits, x);
    if str2double(parts{k}) == x
      break
    end
  end
end
s = strjoin(parts, ',');
end
